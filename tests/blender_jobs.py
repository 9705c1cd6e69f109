"""Blender (bpy) jobs of the reader tests, run in a child process by `readers_data._blender`
(`skingim.io.fbx.run_blender`): Blender's bundled libraries clash with pymeshlab's in one process.

    python -m blender_jobs OUT.npz JOB ARGS...
"""

from __future__ import annotations

import sys

import numpy as np
from readers_data import bar, fan


def write_fbx(bpy, path: str, k: str, fps: str, blend: str) -> dict:
    """The bar skinned to bones b0 (x 0..1.5) and b1 (1.5..3, turning about z by 0.2 rad a frame),
    weights w1 = x / 3, at `fps`, frames 1..k; with `blend`, a second mesh "blob" (a quad at x = 10)
    with a shape key "lift" raising one vertex by 0..1. Written by Blender's FBX exporter in its own
    axes (axis conversion off). Returns what Blender evaluates at each frame (world space)."""
    k, fps, blend = int(k), int(fps), bool(int(blend))
    V, Q = bar()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.fps = fps
    sc.render.fps_base = 1.0
    sc.frame_start, sc.frame_end = 1, k
    me = bpy.data.meshes.new("bar")
    me.from_pydata(V.tolist(), [], Q.tolist())
    me.update()
    ob = bpy.data.objects.new("bar", me)
    sc.collection.objects.link(ob)
    arm = bpy.data.armatures.new("rig")
    ao = bpy.data.objects.new("rig", arm)
    sc.collection.objects.link(ao)
    bpy.context.view_layer.objects.active = ao
    bpy.ops.object.mode_set(mode="EDIT")
    b0 = arm.edit_bones.new("b0")
    b0.head, b0.tail = (0, 0.5, 0.5), (1.5, 0.5, 0.5)
    b1 = arm.edit_bones.new("b1")
    b1.head, b1.tail = (1.5, 0.5, 0.5), (3, 0.5, 0.5)
    b1.parent = b0
    bpy.ops.object.mode_set(mode="OBJECT")
    ob.parent = ao
    mod = ob.modifiers.new("skin", "ARMATURE")
    mod.object = ao
    g0, g1 = ob.vertex_groups.new(name="b0"), ob.vertex_groups.new(name="b1")
    w1 = V[:, 0] / 3.0
    for i in range(len(V)):
        if w1[i] < 1:
            g0.add([i], float(1 - w1[i]), "REPLACE")
        if w1[i] > 0:
            g1.add([i], float(w1[i]), "REPLACE")
    pb = ao.pose.bones["b1"]
    pb.rotation_mode = "XYZ"
    for f in range(1, k + 1):
        pb.rotation_euler = (0.0, 0.0, 0.2 * (f - 1))
        pb.keyframe_insert("rotation_euler", frame=f)
    objs = [ob]
    if blend:
        mq = bpy.data.meshes.new("blob")
        mq.from_pydata([(10, 0, 0), (11, 0, 0), (11, 1, 0), (10, 1, 0)], [], [(0, 1, 2, 3)])
        oq = bpy.data.objects.new("blob", mq)
        sc.collection.objects.link(oq)
        oq.shape_key_add(name="Basis")
        key = oq.shape_key_add(name="lift")
        key.data[2].co = (11, 1, 1)
        for f in range(1, k + 1):
            key.value = (f - 1) / (k - 1)
            key.keyframe_insert("value", frame=f)
        objs.append(oq)
    ref = []
    for f in range(1, k + 1):
        sc.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        rows = []
        for o in objs:
            e = o.evaluated_get(dg)
            m = e.to_mesh()
            co = np.zeros(3 * len(m.vertices))
            m.vertices.foreach_get("co", co)
            M = np.array(e.matrix_world)
            rows.append(co.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3])
            e.to_mesh_clear()
        ref.append(np.concatenate(rows))
    bpy.ops.export_scene.fbx(filepath=str(path), axis_forward="Y", axis_up="Z", bake_anim=True,
                             add_leaf_bones=False, use_armature_deform_only=True,
                             apply_unit_scale=True, apply_scale_options="FBX_SCALE_UNITS",
                             bake_anim_simplify_factor=0.0)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    F = fan(Q) if not blend else np.concatenate([fan(Q), np.array([[16, 17, 18], [16, 18, 19]])])
    return {"P": np.stack(ref), "F": F, "W": np.stack([1 - w1, w1], axis=1), "rest": V}


def armature_only(bpy, path: str) -> dict:
    """One armature with one bone, no mesh, exported as FBX."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ao = bpy.data.objects.new("rig", bpy.data.armatures.new("rig"))
    bpy.context.scene.collection.objects.link(ao)
    bpy.context.view_layer.objects.active = ao
    bpy.ops.object.mode_set(mode="EDIT")
    b = ao.data.edit_bones.new("b")
    b.head, b.tail = (0, 0, 0), (0, 1, 0)
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.export_scene.fbx(filepath=path)
    return {}


def alembic_frames(bpy, path: str, frames: str) -> dict:
    """World positions of the first mesh at the given frames, as Blender's Alembic importer reads them."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.alembic_import(filepath=path, as_background_job=False)
    scene = bpy.context.scene
    ob = next(o for o in scene.objects if o.type == "MESH")
    got = []
    for f in (int(x) for x in frames.split(",")):
        scene.frame_set(f)
        ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
        me = ev.to_mesh()
        co = np.zeros(3 * len(me.vertices))
        me.vertices.foreach_get("co", co)
        M = np.array(ev.matrix_world)
        got.append(co.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3])
        ev.to_mesh_clear()
    return {"P": np.stack(got), "fps": np.float64(scene.render.fps / scene.render.fps_base)}


def write_all(bpy, folder: str) -> dict:
    """In one child process (each costs Blender's start-up): s.fbx (the skinned bar, 5 frames at 30
    fps), b.fbx (the same with the blend-shape quad) and rig.fbx (an armature alone)."""
    out = {f"s_{k}": v for k, v in write_fbx(bpy, f"{folder}/s.fbx", "5", "30", "0").items()}
    out.update({f"b_{k}": v for k, v in write_fbx(bpy, f"{folder}/b.fbx", "5", "30", "1").items()})
    armature_only(bpy, f"{folder}/rig.fbx")
    return out


JOBS = {"write_fbx": write_fbx, "armature_only": armature_only, "alembic_frames": alembic_frames,
        "write_all": write_all}

if __name__ == "__main__":
    from skingim.io.fbx import worker

    sys.exit(worker([sys.argv[1], *sys.argv[3:]], JOBS[sys.argv[2]]))
