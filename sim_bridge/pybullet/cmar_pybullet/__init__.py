"""cmar pybullet bridge: the real Fetch in pybullet behind the headless sim's keys. The
wire format and the keys are the `cmar` package's (`python/` in the repository)."""

try:
    import cmar  # noqa: F401
except ImportError as e:  # a venv made before the bridge used the package
    raise ImportError(
        "the cmar package is not installed: scripts/setup.sh installs python/ into the venv"
    ) from e
