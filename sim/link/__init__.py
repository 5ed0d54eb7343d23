"""The vehicle's MAVLink link: transport (UDP, codecs), peers, signing, stream rates, plausibility limits."""
