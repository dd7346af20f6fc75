"""Train sb3-contrib's RecurrentPPO (an LSTM policy) on the simulator, save it, fly it in the harness.

    pip install 'asteroid_gnc[sb3]'
    python examples/sb3_recurrent_ppo.py --env-steps 1000000 --out runs/sb3/model.zip
    asteroid-gnc evaluate --policy sb3:runs/sb3/model.zip --act greedy --episodes 1000

The environment is :class:`asteroid_gnc.integrations.sb3.SB3VecEnv` over preset ``paper-train`` (the
paper's Table 3-5 ranges, as our own learner trains on): 64 episodes stepped by one jitted call. The
hyper-parameters follow our learner where SB3 has the same knob (discount 0.95, GAE 0.98, 60-step
sequences, 4 epochs, clip 0.2, entropy 0); the network is SB3's default MlpLstmPolicy with a
64-unit LSTM. A JSONL line per rollout (env-steps, wall time, episodes ended and the share that landed)
goes to ``OUT.log.jsonl``.

Budget, measured on the 2-core development machine: 1 M env-steps take ~16 min (1,000-1,800
env-steps/s) and the model does not land yet (0.00 % good landing on 1,000 episodes; our learner,
also at 0 % after 1 M env-steps, reaches 98 % at 20 M in 10-15 min). docs/distributed.md has the
comparison and its commands.
"""

import argparse
import json
import os
import time

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env-steps", type=int, default=1_000_000)
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/sb3/model.zip")
    args = p.parse_args(argv)

    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.callbacks import BaseCallback

    from asteroid_gnc.integrations.sb3 import SB3VecEnv

    torch.set_num_threads(max(1, (os.cpu_count() or 1)))
    venv = SB3VecEnv(args.envs, preset="paper-train", seed=args.seed)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    log_path = os.path.splitext(args.out)[0] + ".log.jsonl"

    class Log(BaseCallback):
        def _on_training_start(self):
            self.t0, self.ends, self.good = time.perf_counter(), 0, 0
            self.f = open(log_path, "w")

        def _on_step(self):
            for info, done in zip(self.locals["infos"], self.locals["dones"]):
                if done:
                    self.ends += 1
                    self.good += info.get("cause") == "landed"
            return True

        def _on_rollout_end(self):
            rec = {"env_steps": self.num_timesteps, "wall_s": time.perf_counter() - self.t0, "episodes": self.ends,
                   "landed_pct": 100.0 * self.good / max(1, self.ends)}  # fmt: skip
            self.f.write(json.dumps(rec) + "\n")
            self.f.flush()
            print(rec, flush=True)
            self.ends = self.good = 0

        def _on_training_end(self):
            self.f.close()

    model = RecurrentPPO(
        "MlpLstmPolicy",
        venv,
        n_steps=60,
        batch_size=960,
        n_epochs=4,
        gamma=0.95,
        gae_lambda=0.98,
        clip_range=0.2,
        ent_coef=0.0,
        learning_rate=3e-4,
        policy_kwargs={"lstm_hidden_size": 64},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.env_steps, callback=Log())
    wall = time.perf_counter() - t0
    model.save(args.out)
    print(f"trained {model.num_timesteps} env-steps in {wall:.0f} s ({model.num_timesteps / wall:.0f} env-steps/s); "
          f"saved {args.out}\nfly it: asteroid-gnc evaluate --policy sb3:{args.out} --act greedy --episodes 1000")  # fmt: skip


if __name__ == "__main__":
    main()
