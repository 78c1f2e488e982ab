"""The MICO over Kinova's own SDK: its USB command layer through ctypes.

:mod:`~robots.mico.kinova.types` (the headers' structures and codes),
:mod:`~robots.mico.kinova.sdk` (the library, typed and checked),
:mod:`~robots.mico.kinova.units` (degrees and the joint convention),
:mod:`~robots.mico.kinova.config` (:class:`KinovaArmConfig`, built once and passed whole),
:mod:`~robots.mico.kinova.arm` (:class:`KinovaMico`, the :class:`~robots.mico.arm.Arm`).
"""

from robots.mico.kinova.arm import KinovaMico
from robots.mico.kinova.config import KinovaArmConfig
from robots.mico.kinova.sdk import DEFAULT_LIBRARY, KinovaSdk

__all__ = ["DEFAULT_LIBRARY", "KinovaArmConfig", "KinovaMico", "KinovaSdk"]
