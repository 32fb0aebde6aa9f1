"""The ``render:`` section: which engine makes the RGB (outputs.rgb) and what the ray-shaded one adds."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from .base import _Strict


class RenderConfig(_Strict):
    """How RGB frames are made: ``raycast`` shades every pixel from the raycaster's hit for it
    (mine_o3d/sensors/raytrace.py: no OpenGL, any number of processes, edges exactly the labels');
    ``filament`` draws them with Open3D's offscreen renderer (EGL and Mesa; one process)."""

    engine: Literal["raycast", "filament"] = Field("raycast", description="raycast = shaded from the rays (no "
                                                                          "OpenGL); filament = Open3D's offscreen "
                                                                          "renderer")
    shadows: bool = Field(True, description="raycast: shadow rays towards the tunnel lamps (true/false)")
    antialias: int = Field(1, ge=1, le=4, description="raycast: s×s rays (count per side) at the pixels on an "
                                                      "object's outline or a depth step, their mean; 1 = one ray a "
                                                      "pixel, exactly the labels' rays")
    relief: float = Field(1.0, ge=0, le=4, description="raycast: strength of the rock's fine relief (fractures, "
                                                       "grain, centimetre bumps) on the shading normal, unitless; "
                                                       "0 = none")
