"""Scenes made for EEVEE or older Blender versions, prepared to render with Cycles as meant.

Cycles renders emission, image-based world light and lamps in the units EEVEE uses, so most
of an EEVEE scene carries over; what does not is changed here and listed in one line per
scene (``SceneFixes.summary``), which ``annotate`` prints and every sample's meta keeps:

- Freestyle lines are switched off (they are drawn on top of the image, not in the scene);
- a world volume (EEVEE's haze) is disconnected: in Cycles it fills every room with fog,
  blurs what depth describes and multiplies the render time;
- see-through materials (windows, glass) are made invisible to camera rays
  (:mod:`render.glass`), so that depth describes what the image shows;
- materials with EEVEE's backface culling (a black box around a room that keeps the sky's
  light out, an inverted-hull outline) get back faces that camera rays pass, as in EEVEE;
  Cycles has no such switch and would show the box from inside. Shadow rays still stop
  there, as EEVEE's shadows do. Their triangles are left out of the camera checks' mesh;
- modifiers textured by Blender's Noise texture (a Displace roughening a pillow) are switched
  off: that texture draws new random values each time the scene is evaluated, so the
  geometry, its depth and every sample would change from run to run;
- linked .blend libraries and image files that are missing are reported with their path
  (Blender renders them as nothing and as magenta).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from . import glass


@dataclass
class SceneFixes:
    changes: list[str] = field(default_factory=list)  # what was changed, in words
    missing: list[str] = field(default_factory=list)  # absolute paths of missing linked files
    see_through: set[str] = field(default_factory=set)  # full names of the materials camera rays pass (wholly or back faces)

    @property
    def summary(self) -> str:
        parts = list(self.changes)
        if self.missing:
            shown = ", ".join(self.missing[:3]) + (f" and {len(self.missing) - 3} more" if len(self.missing) > 3 else "")
            parts.append(f"{len(self.missing)} linked files missing: {shown}")
        return "; ".join(parts) or "renders with Cycles unchanged"


def prepare_for_cycles(scene) -> SceneFixes:
    """Change the loaded ``scene`` where Cycles would not render it as its author meant (see above)."""
    import bpy

    fixes = SceneFixes()
    version = ".".join(str(v) for v in bpy.data.version[:2])
    if scene.render.engine != "CYCLES":
        fixes.changes.append(f"made for {scene.render.engine.replace('BLENDER_', '')} (saved by Blender {version}), "
                             "rendered with Cycles")
    if scene.render.use_freestyle:
        scene.render.use_freestyle = False
        fixes.changes.append("Freestyle lines off")
    if scene.world is None:
        fixes.changes.append("no world: black background")
    elif _drop_world_volume(scene.world):
        fixes.changes.append("world volume (haze) removed")
    materials = [m for m in bpy.data.materials if m.users]
    names = glass.treat_see_through(materials)
    if names:
        fixes.changes.append(f"{len(names)} see-through materials invisible to camera rays ({_listed(names)})")
    culled = [m.name_full for m in materials if m.use_backface_culling and m.name_full not in names and _cull_back_faces(m)]
    if culled:
        fixes.changes.append(f"{len(culled)} materials with backface culling: back faces invisible to camera rays "
                             f"({_listed(culled)})")
    fixes.see_through = set(names) | set(culled)
    random = _random_modifiers_off()
    if random:
        fixes.changes.append(f"{len(random)} modifiers textured by Blender's random Noise texture off "
                             f"(a new shape at every evaluation: {_listed(random)})")
    fixes.missing = missing_files()
    return fixes


def _listed(names, shown: int = 4) -> str:
    return ", ".join(sorted(names)[:shown]) + (", ..." if len(names) > shown else "")


def _cull_back_faces(material) -> bool:
    """Let camera rays pass the back faces of ``material`` (False: it has no Cycles surface)."""
    tree = material.node_tree
    output = tree.get_output_node("CYCLES") if tree is not None else None
    if output is None or not output.inputs["Surface"].is_linked:
        return False
    surface = output.inputs["Surface"].links[0].from_socket
    geometry, path = tree.nodes.new("ShaderNodeNewGeometry"), tree.nodes.new("ShaderNodeLightPath")
    both = tree.nodes.new("ShaderNodeMath")
    both.operation = "MULTIPLY"
    tree.links.new(geometry.outputs["Backfacing"], both.inputs[0])
    tree.links.new(path.outputs["Is Camera Ray"], both.inputs[1])
    mix, transparent = tree.nodes.new("ShaderNodeMixShader"), tree.nodes.new("ShaderNodeBsdfTransparent")
    tree.links.new(both.outputs["Value"], mix.inputs[0])
    tree.links.new(surface, mix.inputs[1])
    tree.links.new(transparent.outputs["BSDF"], mix.inputs[2])
    tree.links.new(mix.outputs["Shader"], output.inputs["Surface"])
    return True


def _random_modifiers_off() -> list[str]:
    """Switch off (render and viewport: the camera checks' triangles come from the latter) each
    modifier whose texture is a Noise texture; ``OBJECT: MODIFIER`` of each."""
    import bpy

    names = []
    for obj in bpy.data.objects:
        for modifier in obj.modifiers:
            texture = getattr(modifier, "texture", None)
            if texture is not None and texture.type == "NOISE" and (modifier.show_render or modifier.show_viewport):
                modifier.show_render = modifier.show_viewport = False
                names.append(f"{obj.name}: {modifier.name}")
    return names


def _drop_world_volume(world) -> bool:
    if world.node_tree is None:
        return False
    output = world.node_tree.get_output_node("CYCLES")
    if output is None or not output.inputs["Volume"].is_linked:
        return False
    for link in list(output.inputs["Volume"].links):
        world.node_tree.links.remove(link)
    return True


def missing_files() -> list[str]:
    """Absolute paths of linked libraries and image files that are not on disk (packed ones are fine)."""
    import bpy

    missing = []
    for library in bpy.data.libraries:
        path = bpy.path.abspath(library.filepath, library=library.library)
        if not os.path.exists(path):
            missing.append(os.path.normpath(path))
    for image in bpy.data.images:
        if image.source not in {"FILE", "SEQUENCE", "TILED"} or image.packed_file is not None or not image.filepath:
            continue
        path = bpy.path.abspath(image.filepath, library=image.library)
        if image.source == "FILE" and not os.path.exists(path):
            missing.append(os.path.normpath(path))
    return sorted(set(missing))
