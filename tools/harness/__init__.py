"""Test and measurement harnesses, apart from the product: network namespaces with loss
(``netns``), hostile frames (``hostile``), round-trip yardsticks (``pingpong`` and its echo
children), the plain-numpy reference of the controller step (``numpy_reference``) and the
event logger of the lossy-network tests (``event_logger``)."""
