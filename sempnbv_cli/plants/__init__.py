"""The plant library: organ builders (stems, leaves, fronds, flowers, branching, phyllotaxis), pots, one
generator per species (`species/`), the library's variants, split and mesh cache (`library`), and the
import of user meshes as labelled plants (`imports`). See docs/plants.md."""
