"""Scenes: geometry + materials + operating point + effects + numerics.

:mod:`gasgrain.scenes.spec` defines the user-facing :class:`Scene` (frozen, validated, loadable
from TOML with ``--set``-style overrides) and the built-in scenes shipped in ``builtin/``.
The solvers of each scene live in sibling modules (``couette``, ``shear``) and are imported
from there; this package imports no JAX so that the CLI starts fast.
"""

from .spec import (
    TABLES as TABLES,
    Bumps as Bumps,
    Effects as Effects,
    Flow as Flow,
    Gas as Gas,
    Geometry as Geometry,
    Material as Material,
    Numerics as Numerics,
    Scene as Scene,
    SceneError as SceneError,
    SideWalls as SideWalls,
    apply_overrides as apply_overrides,
    builtin_scenes as builtin_scenes,
    load_scene as load_scene,
    scene_from_dict as scene_from_dict,
    scene_keys as scene_keys,
    scene_to_dict as scene_to_dict,
    scene_to_toml as scene_to_toml,
)


__all__ = [
    "TABLES", "Bumps", "Effects", "Flow", "Gas", "Geometry", "Material", "Numerics", "Scene",
    "SceneError", "SideWalls", "apply_overrides", "builtin_scenes", "load_scene",
    "scene_from_dict", "scene_keys", "scene_to_dict", "scene_to_toml",
]
