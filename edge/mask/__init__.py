"""Dynamic-pixel masks: where they come from (``base``, ``gt``, ``folder``), how keypoints on them
are dropped (``filter``) and how the masks used are saved (``writer``)."""
