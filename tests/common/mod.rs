pub mod pacmod_loop;
