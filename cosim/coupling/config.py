"""Config sections of the coupling: scheme, acceleration, convergence measures, surrogate."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

from ..core.schema import Boolean, Nested, Number, Text, setting
from .acceleration import ACCELERATIONS
from .schemes import SCHEMES

__all__ = ["AccelerationConfig", "MomentMeasures", "ForceMeasures", "ConvergenceConfig",
           "CouplingConfig", "SurrogateConfig"]


@dataclass(frozen=True, kw_only=True)
class AccelerationConfig:
    type: str = setting(Text(ACCELERATIONS), "iqn-ils",
                        doc="constant relaxation, Aitken's adaptive relaxation, or interface "
                        "quasi-Newton with inverse least squares")
    relaxation: float = setting(Number(gt=0, le=1), 0.5, doc="the constant factor, or the initial one "
                                "(Aitken: first iteration of each window; IQN-ILS: while it has no columns)")
    max_relaxation: float = setting(Number(gt=0), 1.0, doc="Aitken: the factor's largest magnitude (its "
                                    "estimates are clipped to +- this; 1: no over-relaxation)")
    reuse_windows: int = setting(Number(integer=True, ge=0), 0, doc="IQN-ILS: earlier windows whose "
                                 "columns are kept (0: each window starts afresh; see docs/validation.md)")
    filter_limit: float = setting(Number(gt=0, lt=1), 1e-2, doc="IQN-ILS: drop a column whose QR "
                                  "diagonal is below this fraction of the first (Degroote et al. 2009)")


@dataclass(frozen=True, kw_only=True)
class MomentMeasures:
    absolute: float | None = setting(Number("Nm", gt=0), 1e-5, optional=True,
                                     doc="largest norm of the joint-moment residual")
    relative: float | None = setting(Number(gt=0), 1e-3, optional=True,
                                     doc="largest joint-moment residual relative to the moments")


@dataclass(frozen=True, kw_only=True)
class ForceMeasures:
    absolute: float | None = setting(Number("N", gt=0), 1e-3, optional=True,
                                     doc="largest norm of the tendon-force residual")
    relative: float | None = setting(Number(gt=0), 1e-3, optional=True,
                                     doc="largest tendon-force residual relative to the forces")


@dataclass(frozen=True, kw_only=True)
class ConvergenceConfig:
    """A window converges when every given measure holds (null switches one off)."""

    joint_moments: MomentMeasures = setting(Nested(MomentMeasures), factory=MomentMeasures,
                                            doc="measures on the FE -> MBD joint moments")
    tendon_forces: ForceMeasures = setting(Nested(ForceMeasures), factory=ForceMeasures,
                                           doc="measures on the MBD -> FE tendon forces")


@dataclass(frozen=True, kw_only=True)
class CouplingConfig:
    scheme: str = setting(Text(SCHEMES), "sequential",
                          doc="sequential: one exchange per window (the reference workflow); "
                          "implicit: fixed-point iterations per window until converged")
    acceleration: AccelerationConfig = setting(Nested(AccelerationConfig), factory=AccelerationConfig,
                                               doc="implicit scheme: how iterates are updated")
    convergence: ConvergenceConfig = setting(Nested(ConvergenceConfig), factory=ConvergenceConfig,
                                             doc="implicit scheme: when a window has converged")
    min_iterations: int = setting(Number(integer=True, ge=1), 1, doc="implicit: iterations per window "
                                  "before convergence is accepted")
    max_iterations: int = setting(Number(integer=True, ge=1), 30, doc="implicit: iterations after which "
                                  "a window counts as not converged")
    on_nonconvergence: str = setting(Text(("stop", "continue")), "stop",
                                     doc="a window that did not converge stops the run, or is marked "
                                     "and the run goes on")
    moment_scale: float = setting(Number("Nm", gt=0), 1e-3, doc="joint-moment scale of the coupled "
                                  "vector (the acceleration weighs fields by these scales)")
    force_scale: float = setting(Number("N", gt=0), 1.0, doc="tendon-force scale of the coupled vector")

    def _check(self) -> Iterator[tuple]:
        if self.min_iterations > self.max_iterations:
            yield ("min_iterations", self.min_iterations, "must not exceed max_iterations",
                   f"<= {self.max_iterations}")
        c = self.convergence
        if self.scheme == "implicit" and all(v is None for v in (
                c.joint_moments.absolute, c.joint_moments.relative, c.tendon_forces.absolute,
                c.tendon_forces.relative)):
            yield ("convergence", None, "the implicit scheme needs at least one convergence measure",
                   "absolute_Nm / relative / absolute_N")


@dataclass(frozen=True, kw_only=True)
class SurrogateConfig:
    """Interpolation of the FE joint moments over posture and tendon force (free movement).

    A query within ``trust_radius`` of a true FE solve (distance in the scaled
    space: degrees / ``angle_scale``, newtons / ``force_scale``) is answered by
    the surrogate; otherwise the FE model solves and the sample is added. After
    each window the accepted point is checked by a true solve when it lies more
    than ``verify_radius`` from every sample; if surrogate and FE differ by more
    than ``tolerance`` the window is repeated with the refreshed surrogate.
    """

    enabled: bool = setting(Boolean(), False, doc="use the surrogate")
    angle_scale: float = setting(Number("deg", gt=0), 0.0872664626, doc="joint-angle unit of the "
                                 "scaled distance")
    force_scale: float = setting(Number("N", gt=0), 1.0, doc="tendon-force unit of the scaled distance")
    trust_radius: float = setting(Number(gt=0), 1.0, doc="scaled distance within which the surrogate "
                                  "answers")
    verify_radius: float = setting(Number(ge=0), 0.5, doc="scaled distance beyond which an accepted "
                                   "window is verified by a true FE solve")
    tolerance: float = setting(Number("Nm", gt=0), 2e-4, doc="largest surrogate error on the joint "
                               "moments (vector norm) a verification accepts")
