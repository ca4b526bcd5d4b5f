"""Test campaigns of a damping controller: declared cases, impairments, modes and criteria
(``spec``), each case run and measured (``cases``), judged (``criteria``), reported as JUnit
XML and an HTML scorecard (``junit``, ``report``); ``runner`` holds ``upfc-hil campaign``,
``testing`` the pytest entry point."""
