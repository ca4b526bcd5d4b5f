"""Analysis of what runs leave: the matrix-pencil ringdown (``ringdown``), run reports
(``report``) and the headless matplotlib set-up they share (``figures``)."""
