"""sempnbv: semantic-aware predictive next-best-view planning for 3D plant phenotyping."""

__version__ = "0.1.0"
