"""A camera and the networks as one sensor: render the view of a pose, predict its rays.

``RenderedSensor`` has the simulated sensor's interface (``observe(pose)``, ``predict(frame)``),
so the evaluations and ``record`` can swap exact-rays-plus-noise for what semtrack would really
see: an image (``semtrack.render``: the home's materials, furniture, lights, camera effects,
JPEG) turned into rays by a ``NetworkPredictor``. A camera can stand only where a person can:
``can_stand`` says whether a position is clear of the scene's furniture.

    sensor = RenderedSensor(plan, NetworkPredictor.load(), seed=3)
    obs = sensor.observe((2.0, 1.5, 0.3))          # render, JPEG, network -> Observation
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..localize.sensor import SensorFrame
from ..types import Observation

if TYPE_CHECKING:
    from ..floorplan.model import Floorplan
    from ..maps import PlanMaps
    from ..render import RenderConf
    from .predictor import NetworkPredictor


class RenderedSensor:
    """Renders a pose's view of one home and predicts its rays.

    :param plan: the floorplan (or its ``PlanMaps``).
    :param predictor: the networks (``NetworkPredictor``).
    :param seed: seeds the home's scene (materials, furniture, lights), each view's camera height,
        pitch and roll (``render.views.camera_pose_params``: the training distribution) and its
        camera effects. Same seed and poses, same observations.
    :param render: ``RenderConf`` or a dict of overrides (the ``render`` section).
    """

    def __init__(
        self,
        plan: Floorplan | PlanMaps,
        predictor: NetworkPredictor,
        seed: int | np.random.SeedSequence = 0,
        render: RenderConf | dict[str, object] | None = None,
    ) -> None:
        from ..config import coerce
        from ..maps import PlanMaps
        from ..render import RenderConf, Renderer, build_scene

        self.plan = plan.plan if isinstance(plan, PlanMaps) else plan
        self.predictor = predictor
        self.conf = coerce(RenderConf, render, "render")
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
        scene_ss, view_ss = ss.spawn(2)
        self.scene = build_scene(self.plan, int(scene_ss.generate_state(1)[0] >> 1), self.conf)
        self.renderer = Renderer(self.conf)
        self.rng = np.random.default_rng(view_ss)
        from shapely.ops import unary_union
        from shapely.prepared import prep

        fps = self.scene.footprints
        self._furniture = prep(unary_union(fps).buffer(0.05)) if fps else None

    def can_stand(self, x: float, y: float) -> bool:
        """Whether a camera (a person holding it) can stand at (x, y): not inside furniture."""
        if self._furniture is None:
            return True
        from shapely.geometry import Point

        return not bool(self._furniture.contains(Point(float(x), float(y))))

    def camera(self) -> tuple[float, float, float]:
        """A camera height (metres), pitch and roll (degrees) from the training distribution."""
        from ..render.views import camera_pose_params

        return camera_pose_params(self.rng, self.conf, self.scene.ceiling)

    def image(
        self, pose: np.ndarray | tuple[float, float, float], camera: tuple[float, float, float] | None = None
    ) -> np.ndarray:
        """The (H, W, 3) uint8 RGB image a camera at ``pose`` (x, y, yaw) takes, JPEG-decoded as
        a phone would deliver it; ``camera`` = (height m, pitch deg, roll deg), default a draw of
        ``camera()``."""
        import cv2

        from ..render import View

        x, y, yaw = (float(v) for v in pose)
        height, pitch, roll = self.camera() if camera is None else camera
        sample = self.renderer.render(
            self.scene, View(x, y, yaw, height, pitch, roll), seed=int(self.rng.integers(2**31 - 1))
        )
        assert sample.jpeg is not None
        bgr = cv2.imdecode(np.frombuffer(sample.jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert bgr is not None, "the renderer's JPEG does not decode"
        return np.ascontiguousarray(bgr[..., ::-1])

    def observe(self, pose: np.ndarray | tuple[float, float, float]) -> Observation:
        """The networks' rays for the view at ``pose``."""
        return self.predictor.predict(SensorFrame(image=self.image(pose)))

    def predict(self, frame: SensorFrame) -> Observation:
        """``RayPredictor.predict``: the frame's image when it has one, else a render of its pose."""
        if frame.image is not None:
            return self.predictor.predict(frame)
        if frame.pose is None:
            from ..errors import ObservationError

            raise ObservationError("RenderedSensor.predict: the frame has neither an image nor a pose")
        return self.observe(frame.pose)
