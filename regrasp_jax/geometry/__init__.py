"""The part: mesh intake and facets (mesh), built-in parts, grasp classes, placement classes, signed distances."""
