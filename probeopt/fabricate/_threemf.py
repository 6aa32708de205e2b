"""3MF with named materials, through lib3mf (trimesh's 3MF writer has no materials)."""

import numpy as np

MATERIALS = {"kernel": (255, 255, 255), "shell": (20, 20, 20)}


def write_3mf(path, parts: "list[tuple[str, str, object]]") -> None:
    """Write ``parts`` — (object name, material name, trimesh.Trimesh) — as separate mesh
    objects in millimetres, each with its material (a base-material group holding `kernel`
    white and `shell` black) as its object-level property, and one build item each."""
    import lib3mf

    wrapper = lib3mf.get_wrapper()
    model = wrapper.CreateModel()
    model.SetUnit(lib3mf.ModelUnit.MilliMeter)
    group = model.AddBaseMaterialGroup()
    ids = {
        name: group.AddMaterial(name, wrapper.RGBAToColor(*rgb, 255))
        for name, rgb in MATERIALS.items()
    }
    identity = wrapper.GetIdentityTransform()
    for name, material, mesh in parts:
        obj = model.AddMeshObject()
        obj.SetName(name)
        vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float32)
        faces = np.ascontiguousarray(mesh.faces, dtype=np.uint32)
        # ctypes views of the numpy buffers: Position and Triangle are packed float[3]/uint32[3]
        obj.SetGeometry(
            (lib3mf.Position * len(vertices)).from_buffer(vertices),
            (lib3mf.Triangle * len(faces)).from_buffer(faces),
        )
        obj.SetObjectLevelProperty(group.GetUniqueResourceID(), ids[material])
        model.AddBuildItem(obj, identity)
    model.QueryWriter("3mf").WriteToFile(str(path))


def read_3mf_materials(path) -> "dict[str, str]":
    """{object name: material name} of a 3MF file (for the tests and `probeopt export`)."""
    import lib3mf

    wrapper = lib3mf.get_wrapper()
    model = wrapper.CreateModel()
    model.QueryReader("3mf").ReadFromFile(str(path))
    out = {}
    objects = model.GetMeshObjects()
    while objects.MoveNext():
        obj = objects.GetCurrentMeshObject()
        resource, prop, has = obj.GetObjectLevelProperty()
        name = model.GetBaseMaterialGroupByID(resource).GetName(prop) if has else ""
        out[obj.GetName()] = name
    return out
