"""pytorch-kinematics' URDF parse in float64, for the tests that hold our chains to it as the oracle."""

from __future__ import annotations

import contextlib

import pytorch_kinematics.chain as pk_chain
import pytorch_kinematics.frame as pk_frame
import pytorch_kinematics.transforms as pk_tf
import pytorch_kinematics.transforms.transform3d as pk_t3
import pytorch_kinematics.urdf as pk_urdf
import torch


@contextlib.contextmanager
def pk_float64():
    """pytorch-kinematics' URDF parse in float64.

    Its ``urdf._convert_transform`` builds every joint origin in float32 (8.5e-8 m off on the Panda), and
    its transforms, frames and chains default to float32; for the duration of the parse this makes those
    defaults float64, leaving its chain walk and FK (the oracle) as they are.
    """
    fns = [pk_t3.Transform3d.__init__, pk_chain.Chain.__init__, pk_frame.Frame.__init__]
    fns += [pk_frame.Link.__init__, pk_frame.Joint.__init__]
    saved = [f.__defaults__ for f in fns]
    convert = pk_urdf._convert_transform

    def convert64(origin):
        if origin is None:
            return pk_tf.Transform3d()
        rpy = torch.tensor(origin.rpy, dtype=torch.float64)
        return pk_tf.Transform3d(rot=pk_tf.quaternion_from_euler(rpy, "sxyz"), pos=origin.xyz)

    try:
        for f in fns:
            if f.__defaults__:
                f.__defaults__ = tuple(torch.float64 if d is torch.float32 else d for d in f.__defaults__)
        pk_urdf._convert_transform = convert64
        yield
    finally:
        for f, d in zip(fns, saved, strict=True):
            f.__defaults__ = d
        pk_urdf._convert_transform = convert
