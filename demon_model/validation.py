"""Validation while training: one row per validation set (``--val-shards``) in ``val.csv``,
the measures of the network as trained so far (without the parts still untrained)."""

from __future__ import annotations

import torch

from demon_model.networks import DeMoN
from demon_model.runlog import RunLog
from demon_model.stages import inference, set_trainable
from demon_model.train_config import TrainConfig


def validate(model: DeMoN, trained: list[str], stage: str, step: int, config: TrainConfig, device: torch.device,
             log: RunLog) -> None:
    """Score ``model`` on each of ``config.val_shards`` and log the rows at ``step``; the
    parts ``stage`` trains are left training again."""
    from demon_model import evaluate  # with the reference methods' OpenCV, which a run without validation never needs

    model.eval()
    use = inference(trained)
    for spec in config.val_shards:
        rows = evaluate.evaluate_network(model, spec, config.network_size, device, limit=config.val_samples, **use)
        log.write("val", step, {"stage": stage, "shards": spec, **evaluate.summarize(rows)})
    set_trainable(model, stage)
