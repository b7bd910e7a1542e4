"""Render a reference scene (shared/bench/reference-scene.json, or another file of its kind:
the sphere and the clip plane may be left out) with VTK's vtkFixedPointVolumeRayCastMapper
(one ray per pixel, automatic sample-distance adjustment off) and report the times of the
first frame and of further frames of the same scene as JSON.

Usage: render_reference.py SCENE.json VOLUME.nii.gz OUT.png [FURTHER_FRAMES]
"""
import json
import sys
import time

import vtk

scene_path, volume_path, out_path = sys.argv[1:4]
further = int(sys.argv[4]) if len(sys.argv) > 4 else 5
sc = json.load(open(scene_path))

reader = vtk.vtkNIFTIImageReader()
reader.SetFileName(volume_path)
reader.Update()
# The scene's frame: voxel (i, j, k) at (i, j, k) mm; the file's sform is ignored.
change = vtk.vtkImageChangeInformation()
change.SetInputConnection(reader.GetOutputPort())
change.SetOutputOrigin(0.0, 0.0, 0.0)
change.SetOutputSpacing(*sc["spacing"])
change.Update()

tf = sc["tf"]
opacity = vtk.vtkPiecewiseFunction()
for v, a in tf["opacity"]:
    opacity.AddPoint(v, a)
color = vtk.vtkColorTransferFunction()
for v, rgb in tf["color"]:
    color.AddRGBPoint(v, *rgb)
prop = vtk.vtkVolumeProperty()
prop.SetScalarOpacity(opacity)
prop.SetColor(color)
prop.SetScalarOpacityUnitDistance(tf["opacity_unit_distance_mm"])
prop.SetInterpolationTypeToLinear()
prop.ShadeOn()
sh = sc["shading"]
prop.SetAmbient(sh["ambient"])
prop.SetDiffuse(sh["diffuse"])
prop.SetSpecular(sh["specular"])
prop.SetSpecularPower(sh["specular_power"])

mapper = vtk.vtkFixedPointVolumeRayCastMapper()
mapper.SetInputConnection(change.GetOutputPort())
mapper.SetSampleDistance(sc["sample_distance_mm"])
mapper.AutoAdjustSampleDistancesOff()
mapper.SetImageSampleDistance(1.0)
cp = sc.get("clip_plane")
if cp is not None:
    plane = vtk.vtkPlane()
    plane.SetOrigin(*cp["point"])
    plane.SetNormal(*cp["normal_kept"])
    mapper.AddClippingPlane(plane)
volume = vtk.vtkVolume()
volume.SetMapper(mapper)
volume.SetProperty(prop)

sp = sc.get("sphere")
ball = None
if sp is not None:
    src = vtk.vtkSphereSource()
    src.SetCenter(*sp["center"])
    src.SetRadius(sp["radius"])
    src.SetThetaResolution(96)
    src.SetPhiResolution(96)
    smap = vtk.vtkPolyDataMapper()
    smap.SetInputConnection(src.GetOutputPort())
    ball = vtk.vtkActor()
    ball.SetMapper(smap)
    ball.GetProperty().SetColor(*sp["color"])
    ball.GetProperty().SetAmbient(sh["ambient"])
    ball.GetProperty().SetDiffuse(sh["diffuse"])
    ball.GetProperty().SetSpecular(sh["specular"])
    ball.GetProperty().SetSpecularPower(sh["specular_power"])

ren = vtk.vtkRenderer()
ren.SetBackground(*sc.get("background", [0.0, 0.0, 0.0]))
ren.AddVolume(volume)
if ball is not None:
    ren.AddActor(ball)
cam = ren.GetActiveCamera()
c = sc["camera"]
cam.SetPosition(*c["eye"])
cam.SetFocalPoint(*c["look_at"])
cam.SetViewUp(*c["up"])
cam.SetViewAngle(c["vfov_deg"])
ren.ResetCameraClippingRange()
light = vtk.vtkLight()
light.SetLightTypeToHeadlight()
light.SetIntensity(sc["light"].get("intensity", 1.0))
ren.AddLight(light)

win = vtk.vtkRenderWindow()
win.SetOffScreenRendering(1)
win.SetSize(*sc["image"])
win.AddRenderer(ren)

t = time.perf_counter()
win.Render()
first = time.perf_counter() - t
times = []
for _ in range(further):
    volume.Modified()
    t = time.perf_counter()
    win.Render()
    times.append(time.perf_counter() - t)

grab = vtk.vtkWindowToImageFilter()
grab.SetInput(win)
grab.ReadFrontBufferOff()
grab.Update()
writer = vtk.vtkPNGWriter()
writer.SetFileName(out_path)
writer.SetInputConnection(grab.GetOutputPort())
writer.Write()
times.sort()
print(json.dumps({"first_s": first, "further_s": times[len(times) // 2], "further_all_s": times,
                  "vtk": vtk.vtkVersion.GetVTKVersion()}))
