"""`render_volume` of nibabel images, SimpleITK images and numpy arrays equals `brewster
render FILE` of the same data, and an array lands where its geometry says."""

import nibabel as nib
import numpy as np
import pytest
import SimpleITK as sitk

import brewster
from conftest import DATA, assert_same_picture, cli_render, need, read_png

SIZE = ["--width", "160", "--height", "160"]


def cli_picture(tmp_path, file, *args):
    out = tmp_path / "cli.png"
    cli_render([file, "-o", out, *SIZE, *args], tmp_path)
    return read_png(out)


@pytest.mark.parametrize(
    "scan, args",
    [
        ("mricron/ch2.nii.gz", []),
        ("mricron/ch2.nii.gz", ["--view", "left", "--preset", "mr-brain"]),
        ("itk/KmeansTest_T1UCharRaw.nii.gz", []),
    ],
)
def test_a_nibabel_image_renders_as_its_file(tmp_path, scan, args):
    file = need(DATA / scan)
    want = cli_picture(tmp_path, file, *args)
    opts = dict(zip([a[2:] for a in args[::2]], args[1::2]))
    got = brewster.render_volume(nib.load(file), width=160, height=160, **opts)
    assert_same_picture(got, want, scan)


def test_a_simpleitk_image_renders_as_its_file(tmp_path):
    # An oblique, anisotropic int16 volume written by SimpleITK itself.
    rng = np.random.default_rng(7)
    z, y, x = np.mgrid[0:24, 0:40, 0:32]
    blob = 1200.0 * np.exp(-(((x - 16) / 9.0) ** 2 + ((y - 20) / 12.0) ** 2 + ((z - 12) / 7.0) ** 2))
    arr = (blob + rng.normal(0, 20, blob.shape)).astype(np.int16)
    img = sitk.GetImageFromArray(arr)
    img.SetSpacing((0.9, 0.7, 1.6))
    img.SetOrigin((-14.0, 22.5, 3.0))
    c, s = np.cos(0.4), np.sin(0.4)
    img.SetDirection((c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
    file = tmp_path / "oblique.mha"
    sitk.WriteImage(img, str(file))
    want = cli_picture(tmp_path, file, "--preset", "ct-soft-tissue")
    got = brewster.render_volume(sitk.ReadImage(str(file)), width=160, height=160, preset="ct-soft-tissue")
    assert_same_picture(got, want, "SimpleITK image")
    # The image in memory, never written, renders the same.
    got = brewster.render_volume(img, width=160, height=160, preset="ct-soft-tissue")
    assert_same_picture(got, want, "SimpleITK image in memory")


def test_a_scaled_nifti_applies_slope_and_intercept_as_the_loader(tmp_path):
    z, y, x = np.mgrid[0:30, 0:36, 0:28]
    raw = (800 * np.exp(-((x - 14) ** 2 + (y - 18) ** 2 + (z - 15) ** 2) / 60.0)).astype(np.int16)
    img = nib.Nifti1Image(raw.transpose(2, 1, 0).copy(), np.diag([1.2, 1.0, 1.5, 1.0]))
    img.header.set_slope_inter(0.5, -40.0)
    file = tmp_path / "scaled.nii.gz"
    nib.save(img, file)
    want = cli_picture(tmp_path, file)
    got = brewster.render_volume(nib.load(file), width=160, height=160)
    assert_same_picture(got, want, "scaled NIfTI")


def rotated_affine():
    # Voxel → RAS: anisotropic, turned 30° about z and 20° about x, shifted.
    a, b = np.radians(30), np.radians(20)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    m = np.eye(4)
    m[:3, :3] = rz @ rx @ np.diag([1.5, 1.0, 2.0])
    m[:3, 3] = [40.0, -25.0, 12.0]
    return m


def blob_array():
    i, j, k = np.mgrid[0:40, 0:36, 0:24]
    arr = np.zeros((40, 36, 24), np.uint8)
    arr[(i - 10) ** 2 + (j - 25) ** 2 + (k - 8) ** 2 <= 9] = 250  # a ball at (10, 25, 8)
    return arr


def test_a_numpy_array_with_an_affine_renders_as_the_nifti_nibabel_writes(tmp_path):
    arr, affine = blob_array(), rotated_affine()
    file = tmp_path / "affine.nii.gz"
    nib.save(nib.Nifti1Image(arr, affine), file)
    want = cli_picture(tmp_path, file)
    got = brewster.render_volume(arr, affine=affine, width=160, height=160)
    assert_same_picture(got, want, "numpy + affine")
    # A Fortran-ordered copy and a strided view are the same voxels.
    got = brewster.render_volume(np.asfortranarray(arr), affine=affine, width=160, height=160)
    assert_same_picture(got, want, "Fortran order")
    padded = np.zeros((40, 36, 48), np.uint8)
    padded[:, :, ::2] = arr
    got = brewster.render_volume(padded[:, :, ::2], affine=affine, width=160, height=160)
    assert_same_picture(got, want, "strided view")


def test_a_numpy_array_lands_where_its_affine_says():
    arr, affine = blob_array(), rotated_affine()
    vol = brewster.Volume(arr, affine=affine)
    ras = affine @ np.array([10.0, 25.0, 8.0, 1.0])
    lps = np.array([-ras[0], -ras[1], ras[2]])
    assert np.allclose(vol.index_to_world((10, 25, 8)), lps, atol=1e-4)
    assert np.allclose(vol.spacing, [1.5, 1.0, 2.0], atol=1e-6)
    # An orthographic view aimed at that point sees the ball at the image centre.
    s = brewster.Scene()
    v = s.volume(vol)
    s.transfer(v, opacity=[[0, 0], [100, 0], [200, 1]], color=[[0, [1, 1, 1]]])
    s.camera(projection="orthographic", height=60, from_=(lps + [0, -300, 0]).tolist(), at=lps.tolist())
    img = np.asarray(s.render(width=121, height=121, no_jitter=True)).astype(float).sum(axis=2)
    assert img.max() > 100
    ys, xs = np.nonzero(img > 0.5 * img.max())
    assert abs(xs.mean() - 60) < 1.5 and abs(ys.mean() - 60) < 1.5, (xs.mean(), ys.mean())
    # ITK-style geometry: spacing, LPS origin and direction place it the same way.
    lin = np.diag([-1, -1, 1]) @ affine[:3, :3]
    spacing = np.linalg.norm(lin, axis=0)
    itk = brewster.Volume(arr, spacing=spacing, origin=[-affine[0, 3], -affine[1, 3], affine[2, 3]], direction=lin / spacing)
    assert np.allclose(itk.index_to_world((10, 25, 8)), lps, atol=1e-4)


def test_bad_arrays_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="3-D"):
        brewster.Volume(np.zeros((4, 4, 4, 2, 2), np.uint8))
    sheared = np.eye(4)
    sheared[0, 1] = 0.5
    with pytest.raises(brewster.BrewsterError, match="orthonormal"):
        brewster.Volume(np.zeros((4, 4, 4), np.uint8), affine=sheared)
    with pytest.raises(TypeError, match="complex"):
        brewster.Volume(np.zeros((4, 4, 4), np.complex64))
    with pytest.raises(ValueError, match="not both"):
        brewster.render_volume(np.zeros((4, 4, 4), np.uint8), affine=np.eye(4), spacing=(1, 1, 1))
    with pytest.raises(ValueError, match="spacing"):
        brewster.Volume(np.zeros((4, 4, 4), np.uint8), spacing=(1, 2))
    with pytest.raises(brewster.BrewsterError, match="spacing"):
        brewster.Volume(np.zeros((4, 4, 4), np.uint8), spacing=(1, 0, 1))


def test_a_big_endian_array_reads_as_its_values(tmp_path):
    arr = (blob_array().astype(np.int16) * 3)
    affine = rotated_affine()
    want = brewster.render_volume(arr, affine=affine, width=64, height=64)
    got = brewster.render_volume(arr.astype(">i2"), affine=affine, width=64, height=64)
    assert_same_picture(got, want, "big-endian")
