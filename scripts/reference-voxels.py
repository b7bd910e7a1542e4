#!/usr/bin/env python3
"""Independent reading of the voxel values the loader tests assert (gzip/zlib + struct,
no imaging library). Run after scripts/fetch-sample-data.sh; prints what the tests hard-code."""
import gzip, struct, zlib, pathlib

DATA = pathlib.Path(__file__).resolve().parent.parent / "data"

def nifti(rel, points):
    b = gzip.open(DATA / rel).read()
    dim = struct.unpack("<8h", b[40:56]); dt = struct.unpack("<h", b[70:72])[0]
    pix = struct.unpack("<8f", b[76:108]); off = int(struct.unpack("<f", b[108:112])[0])
    fmt = {2: "B", 4: "h", 16: "f", 512: "H"}[dt]; sz = struct.calcsize(fmt)
    nx, ny, nz = dim[1:4]
    val = lambda i, j, k: struct.unpack("<" + fmt, b[off + sz * (i + nx * (j + ny * k)):][:sz])[0]
    print(rel, "dims", dim[1:4], "datatype", dt, "spacing", pix[1:4])
    for p in points:
        print("  ", p, val(*p))

nifti("itk/KmeansTest_T1UCharRaw.nii.gz", [(0, 0, 0), (64, 64, 31), (42, 64, 31), (127, 127, 61), (40, 70, 30)])
nifti("itk/KmeansTest_T1KmeansPrelimSegmentation.nii.gz", [(0, 0, 0), (64, 64, 31), (42, 64, 31), (40, 70, 30)])
nifti("mricron/ch2.nii.gz", [(90, 108, 90), (60, 108, 90), (40, 70, 30), (180, 216, 180)])
raw = (DATA / "itk/BrainProtonDensity3Slices.raw").read_bytes()
print("BrainProtonDensity3Slices", [raw[i + 181 * (j + 217 * k)] for i, j, k in [(90, 108, 1), (50, 60, 0), (120, 150, 2)]])
mha = (DATA / "itk/CorpusCallosumMeanShape.mha").read_bytes()
tag = b"ElementDataFile = LOCAL\n"
d = zlib.decompress(mha[mha.index(tag) + len(tag):])
print("CorpusCallosumMeanShape", [struct.unpack("<f", d[4 * (x + 58 * y):][:4])[0] for x, y in [(0, 0), (29, 15), (10, 20)]])
z = zlib.decompress((DATA / "itk/BrainProtonDensitySliceBorder20.zraw").read_bytes())
print("BrainProtonDensitySliceBorder20.zraw", [z[x + 221 * y] for x, y in [(110, 128), (60, 90)]])
