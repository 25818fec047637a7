"""Image features: grid-bucketed pyramid ORB and stereo matching on rectified pairs.

* :mod:`edge.features.types`: ``Keypoints``, ``StereoKeypoints`` and the pyramid constants;
* :mod:`edge.features.orb`: the extractor (``OrbExtractor``), on :mod:`~edge.features.pyramid`
  and :mod:`~edge.features.grid`;
* :mod:`edge.features.stereo_match`: ``match_stereo`` (row bands, Hamming, sub-pixel refinement);
* :mod:`edge.features.hamming`: vectorised descriptor distances;
* :mod:`edge.features.frontend`: ``StereoFrontend``, both images in two threads, masking, matching.
"""
