"""What a survey's software reads besides the pixels: the images' EXIF/XMP tags, the dataset's map
projection, and (in :mod:`benchmarks.survey`) the side files of ODM, Metashape and Pix4D with the
ground control and checkpoints. Pure functions of typed records: this room imports only the
geometry, the dataset I/O and the error type."""
