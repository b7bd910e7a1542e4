#!/usr/bin/env python3
"""Writes the coordinate test data under crates/volume/tests/data/coords with independent
tools (nibabel, SimpleITK, pynrrd, pydicom from PyPI), and expected.json: for each file,
voxel indices and the world position (LPS, mm) that the writing tool itself assigns to
them, and the index of a bright ball of voxels.

Run once after changing it (pip install nibabel SimpleITK pynrrd pydicom numpy); the
files are small and committed, so the tests need no Python.
"""
import json
import os
import random
import shutil

import nibabel as nib
import nrrd
import numpy as np
import pydicom
import SimpleITK as sitk
from pydicom.dataset import FileDataset, FileMetaDataset
from pydicom.uid import ExplicitVRLittleEndian, generate_uid

OUT = os.path.join(os.path.dirname(__file__), "..", "crates/volume/tests/data/coords")
DIMS = (14, 12, 10)  # i, j, k
BALL = (9, 4, 6)  # the bright ball's centre index
PROBES = [(0, 0, 0), (13, 0, 0), (0, 11, 0), (0, 0, 9), (13, 11, 9), BALL, (3, 7, 2)]


def volume():
    """Voxels x-fastest as a (k, j, i) array: a dim ramp and a ball of 1000 at BALL."""
    k, j, i = np.meshgrid(*[np.arange(n) for n in DIMS[::-1]], indexing="ij")
    v = (i + 3 * j + 7 * k).astype(np.int16)
    r2 = (i - BALL[0]) ** 2 + (j - BALL[1]) ** 2 + (k - BALL[2]) ** 2
    v[r2 <= 2.5**2] = 1000
    return v


def rot(ax, ay, az):
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0])
expected = {}


def record(name, to_lps, kind, values):
    """`values`: the voxels as the writing tool reads them back, indexed [i, j, k]."""
    expected[name] = {
        "kind": kind,
        "dims": list(DIMS),
        "ball": list(BALL),
        "probes": [
            {"index": list(p), "lps": [float(x) for x in to_lps(p)], "value": float(values[p])}
            for p in PROBES
        ],
    }


def nifti(name, cls, sform=None, qform=None, qfac=1, zooms=(1.5, 1.2, 2.5)):
    data = np.transpose(volume(), (2, 1, 0))  # nibabel wants (i, j, k)
    img = cls(data, affine=None)
    h = img.header
    h.set_zooms(zooms)
    if qform is not None:
        h.set_qform(qform, code=1)
        if qfac == -1:
            # nibabel chooses qfac from the determinant of the affine it is given.
            assert h["pixdim"][0] == -1, h["pixdim"][0]
    else:
        h["qform_code"] = 0
    if sform is not None:
        h.set_sform(sform, code=2)
    else:
        h["sform_code"] = 0
    path = os.path.join(OUT, name)
    nib.save(img, path)
    back = nib.load(path)
    aff = back.header.get_best_affine()
    record(name, lambda p: RAS_TO_LPS @ (aff @ np.array([*p, 1.0]))[:3], "nifti", back.get_fdata())


def affine(r, zooms, t):
    a = np.eye(4)
    a[:3, :3] = r @ np.diag(zooms)
    a[:3, 3] = t
    return a


def main():
    if os.path.isdir(OUT):
        shutil.rmtree(OUT)
    os.makedirs(OUT)
    z = (1.5, 1.2, 2.5)
    sform = affine(rot(0.3, -0.2, 0.5), z, (-20.0, 35.0, 12.5))
    qform = affine(rot(-0.4, 0.25, 1.1), z, (5.0, -8.0, 40.0))
    mirrored = affine(rot(0.15, 0.1, -0.35) @ np.diag([1, 1, -1]), z, (30.0, 2.0, -15.0))
    nifti("nifti1-sform.nii.gz", nib.Nifti1Image, sform=sform)
    nifti("nifti1-qform.nii", nib.Nifti1Image, qform=qform)
    nifti("nifti1-qform-qfac.nii", nib.Nifti1Image, qform=mirrored, qfac=-1)
    nifti("nifti1-both.nii", nib.Nifti1Image, sform=sform, qform=qform)
    nifti("nifti2-sform.nii", nib.Nifti2Image, sform=mirrored)
    nifti("nifti1-pixdim.nii", nib.Nifti1Image)

    # MetaImage through SimpleITK (LPS, as ITK writes it).
    img = sitk.GetImageFromArray(volume())
    img.SetSpacing((0.9, 1.1, 2.0))
    img.SetOrigin((-12.0, 7.5, 30.0))
    img.SetDirection(tuple(rot(0.2, 0.6, -0.3).flatten()))
    for name in ("metaimage-rotated.mha", "metaimage-rotated.mhd"):
        sitk.WriteImage(img, os.path.join(OUT, name))
        back = sitk.ReadImage(os.path.join(OUT, name))
        vals = np.transpose(sitk.GetArrayFromImage(back), (2, 1, 0))
        record(name, lambda p, b=back: b.TransformIndexToPhysicalPoint(tuple(int(x) for x in p)), "metaimage", vals)

    # NRRD through pynrrd: attached raw in LPS, detached gzip in RAS.
    dirs = rot(-0.5, 0.3, 0.2) @ np.diag((0.8, 1.3, 1.9))
    origin = np.array([11.0, -4.0, 22.0])
    data = np.transpose(volume(), (2, 1, 0))
    for name, space, detached, enc in (
        ("nrrd-lps.nrrd", "left-posterior-superior", False, "raw"),
        ("nrrd-ras.nhdr", "right-anterior-superior", True, "gzip"),
    ):
        header = {
            "space": space,
            "space directions": dirs.T,  # one row per index axis
            "space origin": origin,
            "encoding": enc,
            "kinds": ["domain", "domain", "domain"],
        }
        nrrd.write(os.path.join(OUT, name), data, header, detached_header=detached)
        vals, _ = nrrd.read(os.path.join(OUT, name))
        to_space = lambda p: origin + dirs @ np.array(p, float)
        if space.startswith("right"):
            record(name, lambda p, f=to_space: RAS_TO_LPS @ f(p), "nrrd", vals)
        else:
            record(name, to_space, "nrrd", vals)

    # An oblique DICOM series through pydicom, files in shuffled order, read back with
    # SimpleITK for its index-to-physical mapping.
    series = os.path.join(OUT, "dicom-oblique")
    os.makedirs(series)
    r = rot(0.35, -0.25, 0.4)
    row_dir, col_dir = r[:, 0], r[:, 1]  # along a row (i), down a column (j)
    normal = np.cross(row_dir, col_dir)
    spacing_ij = (0.7, 0.9)
    slice_gap = 2.2
    origin = np.array([-30.0, 12.0, 55.0])
    vol = volume()
    uid = generate_uid()
    order = list(range(DIMS[2]))
    random.Random(7).shuffle(order)
    for n, k in enumerate(order):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.2"
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = FileDataset(None, {}, file_meta=meta, preamble=b"\0" * 128)
        ds.SOPClassUID = meta.MediaStorageSOPClassUID
        ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
        ds.Modality = "CT"
        ds.SeriesInstanceUID = uid
        ds.StudyInstanceUID = uid
        ds.PatientName = "Coordinates^Test"
        ds.InstanceNumber = n + 1
        ds.Rows, ds.Columns = DIMS[1], DIMS[0]
        ds.PixelSpacing = [spacing_ij[1], spacing_ij[0]]  # row spacing (j), column spacing (i)
        ds.SliceThickness = slice_gap
        ds.ImageOrientationPatient = [float(x) for x in (*row_dir, *col_dir)]
        ds.ImagePositionPatient = [float(x) for x in origin + k * slice_gap * normal]
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.BitsAllocated = 16
        ds.BitsStored = 16
        ds.HighBit = 15
        ds.PixelRepresentation = 1
        ds.RescaleSlope = 1
        ds.RescaleIntercept = -1024
        ds.PixelData = (vol[k] + 1024).astype("<i2").tobytes()
        ds.save_as(os.path.join(series, f"IM{n:04d}.dcm"), enforce_file_format=True)
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(reader.GetGDCMSeriesFileNames(series))
    back = reader.Execute()
    vals = np.transpose(sitk.GetArrayFromImage(back), (2, 1, 0))
    record("dicom-oblique", lambda p: back.TransformIndexToPhysicalPoint(tuple(int(x) for x in p)), "dicom", vals)
    # Where ITK's slice order puts the ball (the centre of its voxels).
    expected["dicom-oblique"]["ball"] = [int(round(c.mean())) for c in np.nonzero(vals == 1000)]

    # The same stack as one enhanced multi-frame file: frames in the shuffled order, each
    # placed by its PlanePositionSequence; orientation and pixel measures shared. Its
    # mapping is the series' (the same slices), as SimpleITK gave it above.
    from pydicom.sequence import Sequence
    from pydicom.dataset import Dataset

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.2.1"  # Enhanced CT
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = FileDataset(None, {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID = meta.MediaStorageSOPClassUID
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "CT"
    ds.Rows, ds.Columns = DIMS[1], DIMS[0]
    ds.NumberOfFrames = DIMS[2]
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated = 16
    ds.BitsStored = 16
    ds.HighBit = 15
    ds.PixelRepresentation = 1
    shared = Dataset()
    orient = Dataset()
    orient.ImageOrientationPatient = [float(x) for x in (*row_dir, *col_dir)]
    shared.PlaneOrientationSequence = Sequence([orient])
    measures = Dataset()
    measures.PixelSpacing = [spacing_ij[1], spacing_ij[0]]
    measures.SliceThickness = slice_gap
    shared.PixelMeasuresSequence = Sequence([measures])
    rescale = Dataset()
    rescale.RescaleSlope = 1
    rescale.RescaleIntercept = -1024
    shared.PixelValueTransformationSequence = Sequence([rescale])
    ds.SharedFunctionalGroupsSequence = Sequence([shared])
    frames = []
    for k in order:
        item = Dataset()
        plane = Dataset()
        plane.ImagePositionPatient = [float(x) for x in origin + k * slice_gap * normal]
        item.PlanePositionSequence = Sequence([plane])
        frames.append(item)
    ds.PerFrameFunctionalGroupsSequence = Sequence(frames)
    ds.PixelData = b"".join((vol[k] + 1024).astype("<i2").tobytes() for k in order)
    ds.save_as(os.path.join(OUT, "dicom-multiframe.dcm"), enforce_file_format=True)
    expected["dicom-multiframe.dcm"] = dict(expected["dicom-oblique"], kind="dicom")

    with open(os.path.join(OUT, "expected.json"), "w") as f:
        json.dump(expected, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
