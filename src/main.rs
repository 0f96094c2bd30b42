fn main() {
    println!("overmend: CLI being written");
}
