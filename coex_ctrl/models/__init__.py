"""The model files shipped with the controller (package data), as paths.

* :data:`EXO_XML`: ``coex.xml``, the exo alone (free base, 8 hinges; docs/model.md).
* :data:`SCENE_XML`: ``scene.xml``, which includes ``coex.xml`` and adds the floor, a
  light, the visual settings and the simulator's ``<option>``.
* :data:`WEARERS_TOML`: ``wearers.toml``, the twelve study wearers and the nominal one.
* :data:`DE_LEVA_TOML`: ``de_leva_male.toml``, de Leva's (1996) male segment table.

The paths point into the installed package, so they hold wherever ``coex_ctrl`` is
imported from (a checkout or ``pip install``).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["DE_LEVA_TOML", "EXO_XML", "MODELS", "SCENE_XML", "WEARERS_TOML"]

MODELS = Path(__file__).resolve().parent
EXO_XML = MODELS / "coex.xml"
SCENE_XML = MODELS / "scene.xml"
WEARERS_TOML = MODELS / "wearers.toml"
DE_LEVA_TOML = MODELS / "de_leva_male.toml"
