pub mod sitl_flight;
