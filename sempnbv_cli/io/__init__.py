"""File formats and run folders: atomic writes (`atomic`), run manifests and resolved configs (`manifest`),
HDF5 dataset schemas with an appending writer and a validating reader (`hdf5`), labelled PLY meshes and
clouds (`ply`). Imports only `geometry.types` below it, so formats never depend on a domain package."""
