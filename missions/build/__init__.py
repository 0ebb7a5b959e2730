"""Building PX4 missions from planned routes: turn geometry (circumscribed polygons, fillets,
imaging spans as PX4 executes the camera items), mission items and sorties (`mission`), and the
DESIGN.md checks every mission must pass (`check`)."""
