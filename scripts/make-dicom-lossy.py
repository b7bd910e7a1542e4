#!/usr/bin/env python3
"""Writes a lossy JPEG baseline DICOM and its uncompressed twin under
crates/volume/tests/data/dicom-lossy with independent tools: Pillow encodes (quality 85)
and decodes the JPEG, pydicom writes both files. expected.json states the error Pillow's
own decode has against the original (maximum and mean absolute), which Brewster's decode
must not exceed by more than one grey level (decoders may round the IDCT differently).

pip install pydicom pillow numpy; the files are small and committed.
"""
import io
import json
import os

import numpy as np
import pydicom
from PIL import Image
from pydicom.dataset import FileDataset, FileMetaDataset
from pydicom.encaps import encapsulate
from pydicom.uid import ExplicitVRLittleEndian, JPEGBaseline8Bit, generate_uid

OUT = os.path.join(os.path.dirname(__file__), "..", "crates/volume/tests/data/dicom-lossy")
mr = pydicom.dcmread(os.path.join(os.path.dirname(pydicom.__file__), "data/test_files/MR_small.dcm"))
a = mr.pixel_array.astype(float)
img8 = np.round(255 * (a - a.min()) / (a.max() - a.min())).astype(np.uint8)
buf = io.BytesIO()
Image.fromarray(img8).save(buf, format="JPEG", quality=85)
jpeg = buf.getvalue()
decoded = np.asarray(Image.open(io.BytesIO(jpeg))).astype(int)
err = np.abs(decoded - img8.astype(int))


def write(name, syntax, pixels):
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.4"
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = syntax
    ds = FileDataset(None, {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID = meta.MediaStorageSOPClassUID
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "MR"
    ds.Rows, ds.Columns = img8.shape
    ds.PixelSpacing = [0.8, 0.8]
    ds.ImagePositionPatient = [0.0, 0.0, 0.0]
    ds.ImageOrientationPatient = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated = 8
    ds.BitsStored = 8
    ds.HighBit = 7
    ds.PixelRepresentation = 0
    ds.PixelData = pixels
    if syntax == JPEGBaseline8Bit:
        ds["PixelData"].VR = "OB"
        ds["PixelData"].is_undefined_length = True
    ds.save_as(os.path.join(OUT, name), enforce_file_format=True)


os.makedirs(OUT, exist_ok=True)
write("original.dcm", ExplicitVRLittleEndian, img8.tobytes())
write("jpeg-baseline-q85.dcm", JPEGBaseline8Bit, encapsulate([jpeg]))
with open(os.path.join(OUT, "expected.json"), "w") as f:
    json.dump({"max_abs_error": int(err.max()), "mean_abs_error": float(err.mean())}, f, indent=1)
    f.write("\n")
print("max", err.max(), "mean", err.mean())
