"""KITTI drift metrics, trajectory file formats, plots and reports."""
