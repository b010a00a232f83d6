"""Models shipped with semtrack: ``small.ckpt`` (the CPU ray networks, see ``MODEL.md``)."""
