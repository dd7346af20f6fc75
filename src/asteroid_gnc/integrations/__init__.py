"""Integrations with other libraries, each an optional extra (see each module)."""
