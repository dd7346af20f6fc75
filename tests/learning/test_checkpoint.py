"""Output files: written through symlinks to their targets, never over a FIFO, socket, device or
folder, and a failed write (disk full) leaves the previous file whole and no temporary file."""

import os
import socket
import stat

import pytest

from asteroid_gnc.learning import checkpoint as ck


def _leftovers(folder) -> list[str]:
    return [n for n in os.listdir(folder) if n.startswith(".tmp-")]


def test_a_symlink_is_written_through_to_its_target(tmp_path):
    (tmp_path / "data").mkdir()
    target = tmp_path / "data" / "report.json"
    target.write_bytes(b"old")
    os.chmod(target, 0o640)
    link = tmp_path / "report.json"
    link.symlink_to(target)
    chain = tmp_path / "again.json"
    chain.symlink_to(link)
    ck.atomic_write_bytes(str(chain), b"new")
    assert link.is_symlink() and chain.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes() == b"new" and stat.S_IMODE(os.stat(target).st_mode) == 0o640  # mode kept
    dangling = tmp_path / "later.json"
    dangling.symlink_to(tmp_path / "data" / "later.json")
    ck.atomic_write_bytes(str(dangling), b"made")
    assert dangling.is_symlink() and (tmp_path / "data" / "later.json").read_bytes() == b"made"
    assert not _leftovers(tmp_path) and not _leftovers(tmp_path / "data")


def test_a_path_that_is_not_a_regular_file_is_never_replaced(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    sock_path = tmp_path / "sock"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(sock_path))
    link = tmp_path / "to-full"
    link.symlink_to("/dev/full")
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    cases = {
        str(fifo): "a FIFO",
        str(sock_path): "a socket",
        "/dev/full": "a character device",
        str(link): "a character device (through the link to /dev/full)",
        str(tmp_path): "a folder",
        str(loop): "cannot be written",
        str(tmp_path / ("x" * 300)): "cannot be written (File name too long)",
        str(tmp_path / "new") + "/": "ends with a path separator",
    }
    try:
        for path, said in cases.items():
            with pytest.raises(ck.OutputError, match=f"^{path}: .*{said.replace('(', '.').replace(')', '.')}"):
                ck.atomic_write_bytes(path, b"data")
    finally:
        sock.close()
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and stat.S_ISSOCK(os.stat(sock_path).st_mode)
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode) and link.is_symlink()
    assert not _leftovers(tmp_path) and not (tmp_path / "new").exists()


def test_a_full_disk_leaves_the_previous_file_and_no_temporary_file(tmp_path, monkeypatch):
    """ENOSPC while writing (the temporary file's writes go to /dev/full): OutputError naming the
    path; the previous file is whole and the temporary file is removed."""
    path = tmp_path / "policy.json"
    path.write_bytes(b"previous")
    made = []

    def full_disk(folder):
        fd, tmp = ck.tempfile.mkstemp(prefix=".tmp-", dir=folder)
        os.close(fd)
        made.append(tmp)
        return os.open("/dev/full", os.O_WRONLY), tmp

    monkeypatch.setattr(ck, "_temp_beside", full_disk)
    with pytest.raises(ck.OutputError, match=f"^{path}: cannot be written .No space left on device.") as e:
        ck.atomic_write_bytes(str(path), b"x" * 100_000)
    assert "\n" not in str(e.value)
    assert path.read_bytes() == b"previous" and made and not os.path.exists(made[0]) and not _leftovers(tmp_path)
    new = tmp_path / "new.json"
    with pytest.raises(ck.OutputError):
        ck.atomic_write_bytes(str(new), b"x")
    assert not new.exists() and not _leftovers(tmp_path)
