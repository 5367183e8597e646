"""Importing Meta-World 3.0.0 and making it run on MuJoCo 4.

MuJoCo 4 widened ``model.eq_data`` from 11 to 12 numbers per constraint: a weld's anchor (3),
relative pose (position 3, quaternion 4) and torque scale (1) are followed by a flag, 1 when
the relative pose is to be computed from ``qpos0`` by ``mj_setConst`` (a weld written without
``relpose``), 0 when the stored pose is used as given. Meta-World's
``SawyerMocapBase.reset_mocap_welds`` assigns an 11-long row to each weld's ``eq_data[i]``,
which numpy refuses on a 12-wide row, so every Meta-World env fails in its constructor.
:func:`apply_mujoco4_patch` replaces that method with one that writes the same 11 numbers and
a 0 flag: Meta-World's weld (identity relative pose, torque scale 5) used as given, as on
MuJoCo 3. On a model whose rows are 11 wide (MuJoCo 3) it runs Meta-World's own method.

Meta-World 3.1 fixes nothing here: it pins ``mujoco==3.3.0``, which this package (MuJoCo >= 4)
cannot install beside it; 3.0.0 asks for ``mujoco>=3.0.0``.
"""

from __future__ import annotations

import importlib.util
import types

import numpy as np

INSTALL_HINT = 'Meta-World is not installed: install the extra with `pip install -e ".[metaworld]"`.'

# A weld's 11 numbers as Meta-World writes them: anchor (0, 0, 0), relative position (0, 0, 0),
# relative quaternion (-1, 0, 0, 0) (the identity), torque scale 5.
_METAWORLD_WELD = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])
_PATCH_MARK = "_lerobot_pointflowmatch_mujoco4_patch"


def metaworld_installed() -> bool:
    """Whether the Meta-World package can be imported, without importing it.

    A folder named ``metaworld`` on ``sys.path`` (a test folder so named is one when pytest
    puts its parent there) imports as an empty namespace package where Meta-World is not
    installed: that does not count.
    """
    try:
        spec = importlib.util.find_spec("metaworld")
    except (ImportError, ValueError, AttributeError):  # e.g. sys.modules["metaworld"] = None
        return False
    return spec is not None and spec.origin is not None  # a namespace package has no origin


def import_metaworld() -> types.ModuleType:
    """``metaworld``, patched for MuJoCo 4 (:func:`apply_mujoco4_patch`).

    Raises:
        ImportError: naming the install extra, when Meta-World (or its ``imageio``, which
            gymnasium's MuJoCo envs import) is missing, or ``metaworld`` is only a folder of
            that name on ``sys.path``.
    """
    try:
        import metaworld
    except ImportError as error:
        raise ImportError(f"{INSTALL_HINT} ({error})") from error
    if getattr(metaworld, "__file__", None) is None:
        raise ImportError(
            f"{INSTALL_HINT} ('metaworld' is only the folder(s) {list(metaworld.__path__)} on sys.path)"
        )
    apply_mujoco4_patch()
    return metaworld


def apply_mujoco4_patch() -> bool:
    """Make ``SawyerMocapBase.reset_mocap_welds`` work on 12-wide ``eq_data`` rows.

    Idempotent (the second call changes nothing) and to be applied before any Meta-World env
    is built, since their constructors call the method.

    Returns:
        True if this call installed the patch, False if it was already there.
    """
    from metaworld.sawyer_xyz_env import SawyerMocapBase

    if getattr(SawyerMocapBase.reset_mocap_welds, _PATCH_MARK, False):
        return False
    original = SawyerMocapBase.reset_mocap_welds

    def reset_mocap_welds(self) -> None:
        """Meta-World's mocap welds, on MuJoCo 3 (11 numbers a row) and 4 (12, with the flag)."""
        model = self.model
        width = model.eq_data.shape[1] if model.eq_data is not None and model.eq_data.ndim == 2 else 11
        if width == 11:
            return original(self)
        if width != 12:
            raise RuntimeError(
                f"model.eq_data rows are {width} wide; the Meta-World patch knows MuJoCo 3 (11) and 4 (12)."
            )
        import mujoco

        if model.nmocap > 0:
            for i in range(model.neq):
                if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
                    model.eq_data[i, :11] = _METAWORLD_WELD
                    model.eq_data[i, 11:] = 0.0  # use this relative pose, do not recompute it

    setattr(reset_mocap_welds, _PATCH_MARK, True)
    reset_mocap_welds.__wrapped__ = original  # type: ignore[attr-defined]
    SawyerMocapBase.reset_mocap_welds = reset_mocap_welds
    return True
