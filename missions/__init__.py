"""Follow-target missions: specs, the runner that flies sim + companion, reports and comparisons."""

__version__ = "0.1.0"
