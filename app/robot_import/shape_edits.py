"""The importer's edits to the shapes of the written URDF: found mesh and texture files point
into the robot folder; a missing visual mesh becomes the link's collision shape, or a stand-in
box, cylinder or sphere; a missing collision mesh becomes the stand-in, except on a foot link,
where the contact sphere is the foot; a foot without a collision sphere gets one (``feet``),
which is the foot both the plan and the physics check use."""

from __future__ import annotations

import numpy as np

from app.model.urdf_tree import Geometry
from app.robot_import.context import ImportContext
from app.robot_import.urdf_edit import (
    add_foot_sphere,
    drop_texture,
    remove_shape,
    replace_geometry,
    replace_with_shape,
    set_mesh_filename,
)


def place_meshes(ctx: ImportContext) -> None:
    """Point every found mesh and texture into the folder; replace the missing ones."""
    for name, link in ctx.tree.links.items():
        usable = [c for c in link.collisions if c.kind != "mesh" or _found(ctx, c)]
        for shape in link.visuals + link.collisions:
            if shape.kind != "mesh":
                continue
            assert shape.filename is not None
            path = ctx.resolver.resolve(shape.filename)
            if path is not None:
                set_mesh_filename(shape.element, ctx.resolver.folder_name(path))
                continue
            if shape.role == "visual" and usable:
                replace_geometry(
                    shape.element,
                    usable[0].element,
                    f"mesh {shape.filename} not found; drawn as the link's collision shape",
                )
                what = "drawn as its collision shape"
                if usable[0].kind == "mesh":
                    found = ctx.resolver.resolve(usable[0].filename or "")
                    assert found is not None
                    set_mesh_filename(shape.element, ctx.resolver.folder_name(found))
            elif shape.role == "collision" and ctx.is_fixed_foot_link(name):
                remove_shape(
                    shape.element,
                    f"mesh {shape.filename} not found; the contact sphere is the foot",
                )
                what = "dropped: the foot's contact sphere is its collision shape"
            else:
                stand_in = ctx.stand_in(name)
                replace_with_shape(
                    shape.element,
                    stand_in,
                    f"mesh {shape.filename} not found; replaced by a {stand_in.kind}",
                )
                what = f"replaced by a {stand_in.kind} sized from the link's joints"
            ctx.warnings.append(
                f"link {name}: {shape.role} mesh {shape.filename!r} not found; {what}"
            )
    for material in ctx.tree.document.getroot().iter("material"):
        texture = material.find("texture")
        if texture is None or not texture.get("filename"):
            continue
        path = ctx.resolver.resolve(texture.get("filename", ""))
        if path is None:
            drop_texture(material, f"texture {texture.get('filename')} not found; dropped")
            ctx.warnings.append(
                f"material {material.get('name')}: texture {texture.get('filename')!r} "
                "not found; dropped"
            )
        else:
            texture.set("filename", ctx.resolver.folder_name(path))


def _found(ctx: ImportContext, shape: Geometry) -> bool:
    return shape.filename is not None and ctx.resolver.resolve(shape.filename) is not None


def add_contact_spheres(ctx: ImportContext) -> None:
    """The contact sphere of each foot that has none in the URDF (``feet``): the foot."""
    for leg, foot in ctx.feet.items():
        if foot.sphere_in_urdf:
            continue
        add_foot_sphere(
            ctx.tree.links[foot.link].element,
            np.asarray(foot.xyz_m),
            foot.sphere_radius_m,
            "contact sphere at the foot point: the foot, planned and simulated",
        )
        ctx.warnings.append(
            f"leg {leg}: no collision sphere at the foot; added a "
            f"{foot.sphere_radius_m * 1000:.0f} mm one to link {foot.link}: the foot, planned "
            "and simulated"
        )
