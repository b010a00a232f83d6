"""The ray networks (depth rays, semantic rays, room type) in torch: models, training, the
paper's published checkpoints, and the learned ``RayPredictor``.

* ``config``: ``NetConf`` (architecture) and ``TrainConf`` (training), frozen dataclasses.
* ``resnet``: ResNet-50 with torchvision's parameter names; ``layers``: the small CPU backbone
  and attention blocks; ``model``: ``RayNet`` (trunk, depth head, semantic head).
* ``reference``: loading the reference implementation's Lightning checkpoints.
* ``data``, ``train``, ``metrics``, ``checkpoint``: ``semtrack train``.
* ``predictor``: ``NetworkPredictor`` (``predict(SensorFrame) -> Observation``).

Importing this package imports nothing heavy; torch loads with the submodules.
"""

__all__ = ["config", "resnet", "layers", "model", "reference", "data", "train", "metrics", "checkpoint", "predictor"]
