"""Property tests run the same examples on every run (derandomized) and without hypothesis's
per-example deadline: a loaded machine must not turn a slow example into a failure."""
from hypothesis import HealthCheck, settings

settings.register_profile('omnifleet', deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile('omnifleet')
