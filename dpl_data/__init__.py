"""dpl_data: the dataset layer (schema, episode files, manifest, conversion, root CLI)."""
