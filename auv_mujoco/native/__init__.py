"""Native (C) hot path of the closed loop, built at install time: the extension ``auv_mujoco.native._core``.

What runs in C (``auv_native.c``; each function a transcription of the numpy reference, in the same order of
operations):

* the eq. (3) force injection as an ``mjcb_control`` callback (reference: ``Plant.reference_forces``),
  evaluated at every RK4 stage without the GIL or a Python frame;
* the PNDSC/NDSC law (reference: ``controllers.dsc.NeuralDSC.step``), one call per control step;
* the loop body of ``ClosedLoop.step`` (leaders, measurement, law, record, plant step), so that ``run()`` makes
  one Python call per block of control steps;
* the hull clearance's branch and bound (reference: ``auv_mujoco.analysis.clearance``), computed from the
  record after the loop. It is not a transcription: its values are certified to the same bound as the numpy
  code's and may differ from them within it.

Exactness: sums run in numpy's order, the build turns floating-point contraction off, and the transcendental
functions are numpy's own float64 inner loops (read from the ufunc objects and validated bit for bit at load
time; libm when that fails). With them the native loop reproduces the numpy reference bit for bit.

Build: the build backend (setuptools + cffi in API mode; setup.py, ``_build.py``) compiles ``auv_native.c`` at
``pip install`` into ``_core.*.so`` inside this package, with ``-O2 -std=gnu11 -ffp-contract=off
-fno-fast-math``; the structs are declared once, in ``auv_native.h``, read by the C compiler and by cffi. The
extension is not linked against libmujoco: it gets ``mj_step`` and ``mjcb_control`` at run time from the
libmujoco the Python bindings loaded. Nothing is compiled at run time, and nothing is loaded from anywhere but
this package's folder (``loader``).

The callback serves the plant activated *in the calling thread* (a thread-local pointer set around each step);
it does nothing for any other MjData, so it cannot be handed to ``mujoco.batch`` or rollout threads as is.

Switches: ``AUV_MUJOCO_NATIVE=0`` (or off/false/no) disables all native code of the loop (the clearance uses the
C kernel whenever the core loads, whatever the switch, so both loop paths record the same clearance); ``AUV_MUJOCO_NATIVE=forces`` keeps
only the force callback (numpy controller, per-step Python loop). Where the extension is absent (no compiler
at install), stale or built for another MuJoCo, the Python implementation runs, with one warning.

Modules: ``mode`` (the switch), ``loader`` (import and checks), ``bindings`` (the structs filled from Python
objects); ``_build`` runs at build time only.
"""

from auv_mujoco.native.bindings import (
    ControllerBinding,
    LoopBinding,
    PlantBinding,
    controller_unsupported,
)
from auv_mujoco.native.loader import (
    EXTENSION,
    NativeLibrary,
    NativeUnavailable,
    forget,
    info,
    library,
    load,
    numpy_loop,
    unavailable_reason,
)
from auv_mujoco.native.mode import ENV, MODES, native_mode, override

__all__ = [
    "ENV", "EXTENSION", "MODES", "ControllerBinding", "LoopBinding", "NativeLibrary", "NativeUnavailable",
    "PlantBinding", "controller_unsupported", "forget", "info", "library", "load", "native_mode", "numpy_loop",
    "override", "unavailable_reason",
]
