"""The report tests build their inputs with the synthetic dataset writers of the training tests."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "training"))
