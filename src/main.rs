//! The `mavnav` command line: a thin layer that parses arguments and calls the library.

fn main() {
    println!("mavnav");
}
