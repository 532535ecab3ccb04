"""The plant: MJCF scene composition, eq. (3) hydrodynamics, vehicle parameters, the MuJoCo fleet."""
