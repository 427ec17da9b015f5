"""cmar pybullet bridge: the real Fetch in pybullet behind the headless sim's keys."""
