# elevate3d refine configuration. Every key with its default; see DESIGN.md for the
# sources. Override on the command line with --set section.key=value.

run:
  backend: builtin  # builtin|remote|identity|reference: model backend (DESIGN.md section 8): builtin needs no weights; remote calls an Open Inference Protocol server at run.endpoint; identity (the models say "no change") and reference (the target is run.reference's render) measure the loop (issue 15)
  endpoint: ""  # string: remote backend: server URL, e.g. http://127.0.0.1:8000 (elevate3d serve, deploy/flux-worker, Triton)
  reference: ""  # string: reference backend: the high-quality model whose renders and normals are the target, placed in the input's frame
  seed: 0  # int: seed of every random draw (DESIGN.md section 2, randomness)
  prompt: ""  # string: object description appended to the fixed prompt (DESIGN.md 5)
  resolution: 512  # int: pixels per view; the paper uses 1024, builtin defaults to 512
  device: "cpu"  # string: reserved for served backends (builtin runs on the CPU)
  method: hfs  # hfs|sdedit|nc-sdedit: texture sampler: HFS-SDEdit (paper) or the SDEdit / NC-SDEdit baselines
  texture_only: false  # bool: ablation: no geometry step; the output keeps the input's UVs
  geometry_only: false  # bool: ablation: the refined image is replaced by the render
  depth_prior: true  # bool: false: λ1 = λ2 = 0 (the paper's Fig. 12 ablation)
  max_views: 0  # int: stop after this many refined views; 0: when the planner stops
  threads: 0  # int: OpenMP threads for the whole run (0: all cores); the result is the same for any count

remote:
  vae_encode: "flux_vae_encode"  # string: served model: image → latent (contract.hpp)
  vae_decode: "flux_vae_decode"  # string: served model: latent → image
  text_encode: "flux_text_encode"  # string: served model: prompt → T5 and CLIP embeddings
  velocity: "flux_velocity"  # string: served model: rectified-flow velocity (FLUX.1-Depth-dev)
  normals: "normals"  # string: served model: view-space normals (Marigold-E2E); empty: none
  connect_timeout: 10  # float: seconds to wait for a connection
  timeout: 600  # float: seconds to wait for one model call's answer
  retries: 2  # int: retries of a call that failed in transport or got 502/503/504
  token_env: ""  # string: environment variable holding a bearer token (empty: none)
  binary: true  # bool: binary tensor extension (false: plain JSON, slower)
  guidance: 10  # float: FLUX guidance sent to a velocity that takes it (authors: 10)

views:
  candidates: 100  # int: candidate pool drawn uniformly on the sphere (authors: 100)
  stop_score: 0.02  # float: greedy planning stops when every candidate scores below
  scoring_resolution: 256  # int: pixels per side when scoring candidates (cheap re-scoring)
  tau: 0.5  # float: refinement mask: seen-cosine below τ (authors: 0.5)
  min_seen_cosine: 0.3  # float: seen-cosine counts a view only where its cosine is at least this
  close: 5  # int: side of the mask's morphological close (authors: 5)
  dilate: 5  # int: side of the mask's dilation (authors: 5)
  depth_tolerance: 0.001  # float: visibility depth test tolerance, fraction of the box diagonal
  significant: 0.5  # float: score ≥ this: significant (full texture + geometry)
  minor: 0.1  # float: score > this: minor (texture inside the mask + geometry)
  negligible: 0.02  # float: score > this: negligible (SDEdit inside the mask); else skip
  negligible_strength: 0.4  # float: SDEdit strength of negligible views (authors: 0.4)

sampler:
  steps: backend  # int or backend: Euler steps N (paper: 30)
  strength: backend  # float or backend: SDEdit strength (paper: t_s = 29 of 30; builtin: 0.5)
  swap_until: backend  # int or backend: HFS swap while N − i > this (paper: t_stop = 18)
  filter_sigma: backend  # float or backend: HFS Gaussian σ in latent pixels at latent height 128 (paper: 4)
  color_fix_sigma: backend  # float or backend: keep the input's colour below this Gaussian σ (latent px at height 128; 0 off, paper)
  blend_until_step: backend  # int or backend: last masked-blend step (authors: 25)
  time_shift: backend  # bool or backend: FLUX's resolution-dependent time shift (builtin: off)

builtin:
  patch_aggregation: tent  # average|tent|centre: patch posterior to pixel: trapezoid mean of the covering patches, tent-weighted centres, or the centred patch's pixel (models/patch_prior.hpp)
  patch_stride: 3  # int: average and tent aggregation: patch positions on a grid of this stride (tent: ≤ 4)

normals:
  relief_strength: 1  # float: luminance relief: pixels of height per unit of luma
  relief_sigma_fine: 0.8  # float: luminance relief: band-pass lower scale (pixels)
  relief_sigma_coarse: 6  # float: luminance relief: band-pass upper scale (pixels)

geometry:
  l0_lambda: 0.25  # float: L0 smoothing λ of the base normals (supplementary A.3: 0.25)
  l0_kappa: 2  # float: L0 smoothing β growth κ (Xu et al.: 2)
  l0_beta_max: 100000  # float: L0 smoothing last β (1e5)
  blend: udn  # udn|rnm|whiteout: detail-normal blending (paper: UDN)
  bini_k: 1  # float: BiNI sigmoid sharpness k (authors: 1; BiNI: 2)
  lambda1: 0.008  # float: depth-prior weight λ1 on the foreground (eq. 1; authors: 0.008)
  lambda2: 0.1  # float: extra prior weight λ2 outside the refinement mask (authors: 0.1)
  cg_tolerance: 0.001  # float: BiNI inner CG relative tolerance (1e-3)
  outer_tolerance: 1e-05  # float: BiNI stop on relative energy change below (1e-5)
  max_outer_iterations: 150  # int: BiNI outer iteration cap (BiNI: 150)
  filter_low: 0.4  # float: reliability filter: least kept bilateral weight (0.4)
  filter_high: 0.6  # float: reliability filter: largest kept bilateral weight (0.6)
  filter_erosion: 3  # int: reliability filter: erosion side, odd (3)

fusion:
  method: displacement  # displacement|poisson: displacement: only what each view asks changes (geometry/displacement.hpp); poisson: the paper's whole-mesh screened Poisson (the keys below it)
  detail_surface: faces  # faces|shading: displacement: the built-in relief is added to the mesh's faces (a flat relief changes nothing) or to the surface its shading normals show (removes facets too)
  shading_crease_deg: 30  # float: displacement, shading: corner normals further than this many degrees from their face count as a crease and the face keeps its own normal there (30; 180: none)
  detail_null: render  # render|flat: displacement: the built-in relief is measured against the relief of the render the view was refined from (only what the refinement changed) or against flat (all of it)
  detail_residual: grow  # grow|difference: displacement, render null: only the relief the refinement added beyond the render's (grow) or all of its change, lost relief included (difference)
  min_cosine: 0.35  # float: displacement: a view changes pixels whose camera cosine is at least this (0.35)
  margin_pixels: 3  # int: displacement: the change region keeps this far from silhouettes and depth steps (3)
  feather_pixels: 4  # int: displacement: width of the feather across the change region's border (4)
  free_boundary: true  # bool: displacement: the change region's border follows the normals, the input's vertices anchor (false: depth change 0 around the region)
  anchor_weight: 10  # float: displacement: weight pinning the depth change to 0 at the input's vertices (10; 0: none)
  epsilon: 0.05  # float: displacement: residual slope or depth (pixels) above which faces are subdivided (0.05)
  max_edge_pixels: 2  # float: displacement: subdivide until projected edges are at most this long (2)
  max_faces: 2000000  # int: displacement: cap of the refined mesh's faces (2M; the log says when it bites)
  phong_shape: 0  # float: displacement: new midpoints on the Phong surface of the normals (0: on the facets)
  frontal_cosine: 0.1  # float: faces seen with |n·d| at least this are replaced (0.1)
  min_island_fraction: 0.05  # float: patch islands below this fraction of the diagonal dropped (0.05)
  merge_distance: 1e-06  # float: merge vertices closer than this fraction of the diagonal (1e-6)
  min_component_fraction: 0.01  # float: drop components with fewer than this fraction of faces (0.01)
  points: 1000000  # int: oriented points sampled for Poisson (1M)
  octree_depth: 9  # int: screened Poisson octree depth (9)
  density_trim: 0  # float: trim vertices below this density quantile (0: off, as the authors)

texture:
  cos_low: 0.3  # float: projection weight smoothstep lower edge (0.3)
  cos_high: 1  # float: projection weight smoothstep upper edge (1)
  unrefined_weight: 1e-08  # float: weight factor of views not refined yet (1e-8)
  depth_tolerance_pixels: 2  # float: projection occlusion tolerance in pixels of the view
  residual: true  # bool: over a textured mesh the refined views add their change to its texture (false: their colours replace it)
  residual_floor: 0.00196078431372549  # float: a pixel's colour change below this counts as none (1/510: half an 8-bit step)

export:
  keep_uvs: true  # bool: displacement fusion: export the input's UV layout and materials, textures re-baked at their sizes (false: a new atlas)
  faces: 100000  # int: decimate the result to at most this many faces (100k)
  resolution: 4096  # int: baked texture size (4096)
  gutter: 4  # int: atlas gutter in texels (4)
  padding_passes: 100  # int: 8-neighbour dilation passes into the gutter (100)
