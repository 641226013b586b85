"""spharm-tools public Python API: plain Python and numpy, no Blender needed.

    import spharm_tools.core as sp
    V, F = sp.load_mesh("bunny.ply")
    sp.check_mesh(V, F)
    S = sp.parameterize(V, F)
    C = sp.expand(V, S, 85)
    Vi, Fi = sp.icosphere(5)
    R = sp.reconstruct(C, Vi)

Each name lives in the module of its step (one per step of the paper); this module only
gathers them. Conventions are stated in spharm_tools.expansion.
"""
from .errors import Cancelled, MeshError, SpharmError
from .mesh_io import load_mesh, save_mesh
from .formats import load_coefficients, load_segmentation, load_sphere, save_coefficients
from .segmentation import segmentation_to_mesh
from .mesh_check import check_mesh, mesh_facts
from .expansion import expand, sph_harm, sphere_angles, vertex_sphere_areas
from .reconstruction import compression_ratio, reconstruct, reconstruction_error, vertex_normals
from .sampling import icosphere, latlong_grid
from .distortion import distortion_costs
from .parameterization import parameterization_quality, parameterize
from .registration import (Registration, RegistrationFoldError, align_foe, align_landmarks,
                           register_landmarks, stps)
from .morph import Morph, landmark_points, morph
from .sh_rotation import euler_zyz, rotate_coefficients, wigner_real
from .shrec import ShrecAlignment, align_shrec
from .correspondence import Correspondence, refine_correspondence
from .population import Study, run_cohort
from .proxy import Proxy, genus0_proxy, sphere_map, transfer_map
from .population.evaluation import shape_model_quality

__all__ = [
    "Cancelled", "MeshError", "SpharmError",
    "load_mesh", "save_mesh", "check_mesh", "mesh_facts",
    "load_sphere", "load_coefficients", "save_coefficients", "load_segmentation",
    "segmentation_to_mesh",
    "expand", "sph_harm", "sphere_angles", "vertex_sphere_areas",
    "reconstruct", "reconstruction_error", "compression_ratio", "vertex_normals",
    "icosphere", "latlong_grid",
    "distortion_costs",
    "parameterize", "parameterization_quality",
    "align_landmarks", "stps", "register_landmarks", "align_foe", "Registration",
    "RegistrationFoldError",
    "run_cohort", "Study", "shape_model_quality",
    "rotate_coefficients", "euler_zyz", "wigner_real", "align_shrec", "ShrecAlignment",
    "morph", "Morph", "landmark_points",
    "refine_correspondence", "Correspondence",
    "genus0_proxy", "transfer_map", "sphere_map", "Proxy",
]
