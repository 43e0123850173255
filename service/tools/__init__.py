"""Offline tools around the service: the dissertation's scenarios (``scenarios``,
``fa_scenarios``), figures (``plots``), a MAVLink ground-station client (``gcs``) and the
``sitl --demo`` client (``demo``). The service's core never imports them."""
