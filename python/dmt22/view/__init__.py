"""What a person looks at: panels of a stream, the rerun viewer, videos and figures.

- :mod:`dmt22.view.panels`: raw and filtered events, the ROI, the TBR frame and the class
  probabilities of each step, as arrays.
- :mod:`dmt22.view.viewer`: ``dmt22 view`` (rerun).
- :mod:`dmt22.view.render`: ``dmt22 render``, the panels as a video.
- :mod:`dmt22.view.plots`: matplotlib figures of filter statistics and classification results.
"""
