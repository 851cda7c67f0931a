"""See-through materials (glass, windows, clear plastic): made invisible to camera rays.

Through a window the Z pass would give the depth of the pane while the image shows what
lies behind it (or a reflection): the pair's ground truth would not describe its image.
Of the two cures, marking such pixels unknown or looking through the glass, this module
does the second: a see-through material's surface becomes a pure Transparent BSDF. Camera
rays then pass straight through, so image and depth both show what is behind the glass
(Cycles writes the Z pass at the first surface with an alpha of at least the view layer's
alpha threshold, 0.5 by default, which a fully transparent surface is not); light still
passes the window. The panes' triangles are also left out of the mesh the camera checks
ray-cast. Reflections on glass and refraction through thick glass are lost, which keeps
image and depth consistent.

A material is see-through when what a camera ray meets at its surface is at least half
transparent: Transparent, Glass and Refraction BSDFs, a Principled BSDF with transmission
or alpha set to let half through, mixed by constant factors or by the Light Path node (a
camera ray is a camera ray, not a shadow ray). A factor driven by a texture (a cut-out
leaf, a decal's alpha) varies over the surface: such materials are left alone, Cycles'
alpha threshold already keeps depth and image together there.
"""

from __future__ import annotations

#: Light Path outputs that are 1 for the rays leaving the camera (every other one is 0).
_CAMERA_RAY_OUTPUTS = {"Is Camera Ray"}
_SEE_THROUGH = {"BSDF_TRANSPARENT", "BSDF_GLASS", "BSDF_REFRACTION"}


def _factor(socket) -> float | None:
    """The value of a factor input for a camera ray (None: it varies over the surface)."""
    if not socket.is_linked:
        return float(socket.default_value)
    link = socket.links[0]
    if link.from_node.type == "LIGHT_PATH":
        return 1.0 if link.from_socket.name in _CAMERA_RAY_OUTPUTS else 0.0
    if link.from_node.type == "VALUE":
        return float(link.from_socket.default_value)
    return None


def _transparency(socket, depth: int = 0) -> float | None:
    """The share of a camera ray that passes the shader plugged into ``socket`` (None: varies)."""
    if not socket.is_linked or depth > 32:
        return 0.0
    node = socket.links[0].from_node
    if node.type in _SEE_THROUGH:
        return 1.0
    if node.type == "BSDF_PRINCIPLED":
        values = [_factor(node.inputs["Transmission Weight"])]
        alpha = _factor(node.inputs["Alpha"])
        values.append(None if alpha is None else 1.0 - alpha)
        if None in values:
            return None
        return max(values)
    if node.type == "MIX_SHADER":
        factor = _factor(node.inputs[0])
        first, second = _transparency(node.inputs[1], depth + 1), _transparency(node.inputs[2], depth + 1)
        if factor is None or first is None or second is None:
            return None
        return (1.0 - factor) * first + factor * second
    if node.type == "ADD_SHADER":
        parts = [_transparency(node.inputs[i], depth + 1) for i in (0, 1)]
        return None if None in parts else min(1.0, sum(parts))
    return 0.0


def is_see_through(material) -> bool:
    """A material whose surface lets at least half of a camera ray through (see the module docstring)."""
    if material is None or material.node_tree is None:
        return False
    output = material.node_tree.get_output_node("CYCLES")
    if output is None:
        return False
    transparency = _transparency(output.inputs["Surface"])
    return transparency is not None and transparency >= 0.5


def make_invisible(material) -> None:
    """Replace the material's Cycles surface by a white Transparent BSDF (no volume either)."""
    tree = material.node_tree
    output = tree.get_output_node("CYCLES")
    transparent = tree.nodes.new("ShaderNodeBsdfTransparent")
    transparent.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    tree.links.new(transparent.outputs["BSDF"], output.inputs["Surface"])
    for link in list(output.inputs["Volume"].links):
        tree.links.remove(link)


def treat_see_through(materials) -> list[str]:
    """Make every see-through material of ``materials`` invisible to camera rays; their full names."""
    names = []
    for material in materials:
        if is_see_through(material):
            make_invisible(material)
            names.append(material.name_full)
    return sorted(names)
