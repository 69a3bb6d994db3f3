//! The filesystem shell of the core: scene directories, masks as PNG, meshes as OBJ, results.
