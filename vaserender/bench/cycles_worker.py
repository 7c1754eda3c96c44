"""Render a studio scene with Blender Cycles, for the render benchmark's comparison.

Run by ``vaserender bench render --blender PYTHON`` as ``PYTHON cycles_worker.py JOB``
under an interpreter that has the ``bpy`` module (``make blender`` builds one in
``.venv-blender``). It imports only ``bpy`` and NumPy, never vaserender: ``bpy`` 5.0
needs NumPy 1.x, so it lives in its own environment.

The job (JSON) gives the image size, the thread count, the camera and light
matrices, the materials, the meshes (an ``.npz`` of float32 vertices and int32
faces) and the runs: each run renders every vase with one setting (samples,
denoising, bounces), one long-lived scene in which only the vase's mesh is
replaced, the way a Blender user would script it. Each image's time runs from the
mesh update to the 8-bit PNG on disk; the linear colour is then saved (untimed) as
``.npy`` for the PSNR. The timings go to ``JOB``'s ``result`` path as JSON.
"""

from __future__ import annotations

import json
import os
import sys
import time

import bpy
import numpy as np
from mathutils import Matrix


def _node_material(name):
    """A material with an empty node tree but its output: ``(material, nodes, links, output)``."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    return mat, nodes, links, nodes.new("ShaderNodeOutputMaterial")


def _material_emission(name, colour, strength):
    """An emitter lit on its front side only (Mitsuba's area lights emit one way)."""
    mat, nodes, links, out = _node_material(name)
    front = nodes.new("ShaderNodeEmission")
    front.inputs["Color"].default_value = (*colour, 1.0)
    front.inputs["Strength"].default_value = strength
    back = nodes.new("ShaderNodeEmission")
    back.inputs["Strength"].default_value = 0.0
    side = nodes.new("ShaderNodeNewGeometry")
    mix = nodes.new("ShaderNodeMixShader")
    links.new(side.outputs["Backfacing"], mix.inputs["Fac"])
    links.new(front.outputs["Emission"], mix.inputs[1])
    links.new(back.outputs["Emission"], mix.inputs[2])
    links.new(mix.outputs["Shader"], out.inputs["Surface"])
    return mat


def _material_diffuse(name, colour, attribute=None):
    """A diffuse material of ``colour``, or of the mesh's colour ``attribute`` when given."""
    mat, nodes, links, out = _node_material(name)
    bsdf = nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (*colour, 1.0)
    if attribute is not None:
        attr = nodes.new("ShaderNodeAttribute")
        attr.attribute_name = attribute
        links.new(attr.outputs["Color"], bsdf.inputs["Color"])
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def _material_glaze(name, colour, roughness, ior):
    """Principled BSDF: a diffuse base under a GGX dielectric coat, like Mitsuba's roughplastic."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["IOR"].default_value = ior
    bsdf.inputs["Metallic"].default_value = 0.0
    return mat


def _mesh(name, vertices, faces, material, smooth):
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(vertices))
    me.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    me.loops.add(faces.size)
    me.loops.foreach_set("vertex_index", np.ascontiguousarray(faces, dtype=np.int32).ravel())
    me.polygons.add(len(faces))
    me.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    if smooth:
        me.shade_smooth()
    me.materials.append(material)
    return me


def _object(name, data, matrix=None):
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    if matrix is not None:
        obj.matrix_world = Matrix(matrix)
    return obj


def build_scene(job, meshes):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    scene.render.resolution_x = scene.render.resolution_y = int(job["size"])
    scene.render.resolution_percentage = 100
    scene.render.threads_mode = "FIXED"
    scene.render.threads = int(job["threads"])
    scene.render.use_persistent_data = True
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = float(job["exposure"])
    scene.view_settings.gamma = 1.0
    scene.display_settings.display_device = "sRGB"
    cy.use_adaptive_sampling = False
    cy.pixel_filter_type = "BOX"
    cy.filter_width = 1.0
    cy.sample_clamp_direct = 0.0
    cy.sample_clamp_indirect = 0.0
    cy.blur_glossy = 0.0
    cy.caustics_reflective = True
    cy.caustics_refractive = True
    cy.transparent_max_bounces = 0
    cy.transmission_bounces = 0
    cy.volume_bounces = 0
    world = bpy.data.worlds.new("black")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world

    cam_data = bpy.data.cameras.new("camera")
    cam_data.sensor_fit = "VERTICAL"
    cam_data.angle = np.radians(job["camera"]["fov"])
    cam_data.clip_start = job["camera"]["near"]
    cam_data.clip_end = job["camera"]["far"]
    scene.camera = _object("camera", cam_data, job["camera"]["matrix"])

    for i, light in enumerate(job["lights"]):
        mat = _material_emission(f"light_{i}", light["colour"], light["intensity"])
        quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
        mesh = _mesh(f"light_{i}", quad, np.array([[0, 1, 2], [0, 2, 3]]), mat, False)
        obj = _object(f"light_{i}", mesh, light["matrix"])
        obj.visible_camera = False  # Mitsuba's hide_emitters

    if "backdrop_v" in meshes:
        graded = "backdrop_c" in meshes  # per-vertex albedo: the floor-to-wall grade
        backdrop = _material_diffuse("backdrop", job["backdrop"]["colour"], "grade" if graded else None)
        me = _mesh("backdrop", meshes["backdrop_v"], meshes["backdrop_f"], backdrop, True)
        if graded:
            grade = me.color_attributes.new("grade", "FLOAT_COLOR", "POINT")
            rgba = np.concatenate([meshes["backdrop_c"], np.ones((len(meshes["backdrop_c"]), 1))], axis=1)
            grade.data.foreach_set("color", np.ascontiguousarray(rgba, dtype=np.float32).ravel())
        _object("backdrop", me)
    m = job["material"]
    glaze = _material_glaze("glaze", m["colour"], m["roughness"], m["ior"])
    vase = _object("vase", _mesh("vase", np.zeros((3, 3), np.float32), np.array([[0, 1, 2]]), glaze, True))
    return scene, vase, glaze


def set_vase(vase, glaze, vertices, faces):
    old = vase.data
    vase.data = _mesh("vase", vertices, faces, glaze, True)
    bpy.data.meshes.remove(old)


def linear_pixels(path):
    image = bpy.data.images.load(path)
    w, h = image.size
    px = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(px)
    bpy.data.images.remove(image)
    return px.reshape(h, w, 4)[::-1, :, :3].copy()


def run(job):
    meshes = dict(np.load(job["meshes"]))
    scene, vase, glaze = build_scene(job, meshes)
    cy = scene.cycles
    out_dir = job["out"]
    result = {"blender": bpy.app.version_string, "runs": {}}
    for spec in job["runs"]:
        label = spec["label"]
        cy.samples = int(spec["samples"])
        cy.use_denoising = bool(spec["denoise"])
        if spec["denoise"]:
            cy.denoiser = "OPENIMAGEDENOISE"
            cy.denoising_input_passes = "RGB_ALBEDO_NORMAL"
            cy.denoising_prefilter = "ACCURATE"
            cy.denoising_quality = spec.get("denoise_quality", "HIGH")
        cy.max_bounces = cy.diffuse_bounces = cy.glossy_bounces = int(spec["max_bounces"])
        times = []
        for i in range(int(job["vases"])):
            cy.seed = int(spec.get("seed", 0)) + i
            settings = scene.render.image_settings
            settings.file_format, settings.color_mode, settings.color_depth = "PNG", "RGB", "8"
            scene.render.filepath = os.path.join(out_dir, f"{label}_{i}.png")
            t = time.perf_counter()
            set_vase(vase, glaze, meshes[f"vase_{i}_v"], meshes[f"vase_{i}_f"])
            bpy.ops.render.render(write_still=True)
            times.append(time.perf_counter() - t)
            settings.file_format, settings.color_mode, settings.color_depth = "OPEN_EXR", "RGB", "32"
            exr = os.path.join(out_dir, f"{label}_{i}.exr")
            bpy.data.images["Render Result"].save_render(filepath=exr)
            np.save(os.path.join(out_dir, f"{label}_{i}.npy"), linear_pixels(exr))
            os.remove(exr)
        result["runs"][label] = {"seconds": times}
    return result


def main(argv):
    with open(argv[1]) as f:
        job = json.load(f)
    result = run(job)
    with open(job["result"] + ".tmp", "w") as f:
        json.dump(result, f)
    os.replace(job["result"] + ".tmp", job["result"])


if __name__ == "__main__":
    main(sys.argv)
