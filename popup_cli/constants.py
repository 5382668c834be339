"""Tolerances and defaults used across popup, in one place."""

#: ``|n·b|`` below this is treated as a grazing ray (plane seen edge-on, ~85°).
GRAZING_COS = 0.087

#: A popped-up depth whose ratio to the measured depth exceeds this (or falls
#: below its inverse) is implausible: the measured depth is kept there.
MAX_DEPTH_RATIO = 1.5

#: Default RANSAC inlier threshold on the plane distance, relative to the distance.
RANSAC_THRESHOLD = 0.05

#: Default minimum segment area as a fraction of the sphere (4π sr).
MIN_AREA = 0.001

#: A segment whose best plane explains less than this share of its solid angle
#: is split (a leak through a gap in the boundary map).
MIN_INLIER_FRACTION = 0.9

#: Mesh faces whose vertices lie on different planes with a depth ratio above
#: this are occlusion edges and are dropped.
OCCLUSION_RATIO = 1.25

#: Largest angle (degrees) between a plane's normal and +y for it to count as floor.
FLOOR_MAX_TILT_DEG = 15.0

#: A mesh vertex takes its plane's exact depth only within this ratio of the
#: interpolated popped-up depth there (else the interpolated depth).
VERTEX_SNAP_RATIO = 1.05

#: Ways ``popup predict`` shows the network each panorama, averaged (1, 2 or 4:
#: :func:`popup_cli.predict.run_views`); 2 = as it is and mirrored.
VIEWS = 2
