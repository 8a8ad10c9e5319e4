"""Run-level fields both training stages share (completion_train, stereo_train): threads, workers, device."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class TrainRunFields(BaseModel):
    """How a training or evaluation run uses the machine; the stage configs add what they train and how."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    threads: int = Field(1, ge=1, le=256, description="torch CPU threads (1 is fastest on shared cores)")
    workers: int = Field(0, ge=0, le=64, description="DataLoader worker processes (0: load in the main process)")
    device: str = Field("cpu", description="torch device: cpu or cuda[:k] (under torchrun cuda means cuda:LOCAL_RANK)")
