"""The plant: the five-link robot, its force elements, pneumatics, gas, sensors, floor."""
